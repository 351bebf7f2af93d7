"""The observers and controllers beside the paper's: each checked against its own
closed-form behaviour, computed in the test."""

from __future__ import annotations

import numpy as np
import pytest

from armtrack import Robot, simulate
from armtrack.errors import ConfigError, GainError
from armtrack.parts.controllers import (
    BacksteppingController,
    ComputedTorqueController,
    PDGravityController,
    TorqueLimited,
)
from armtrack.parts.observers import DirtyDerivativeObserver, ModelBasedObserver
from armtrack.reference import Reference
from armtrack.trajectories import ExponentialApproach, paper_case


def test_computed_torque_error_follows_the_linear_second_order_solution(paper: Robot) -> None:
    # With the model-based observer started on the true state (q̂0 = q0, v̂0 = v0 = 0) its
    # estimate is exact, so z1 obeys z̈ + 2ω ż + ω² z = 0: z(t) = (z0 + (ż0 + ω z0) t) e^{−ωt}.
    omega = 10.0
    ctrl = ComputedTorqueController(paper, K_p=omega**2, K_d=2 * omega)
    z0 = np.array([0.2, -0.1])
    res = simulate(paper, paper_case(2), ctrl, ModelBasedObserver(paper), t_final=1.0, q0=z0, output_dt=0.01)
    zdot0 = np.zeros(2) - np.ones(2)  # q̇0 − q̇_d(0) with q̇_d(0) = cos 0 = 1
    t = res.t[:, None]
    expected = (z0 + (zdot0 + omega * z0) * t) * np.exp(-omega * t)
    np.testing.assert_allclose(res.tracking_error, expected, atol=1e-8)


def test_model_based_observer_error_decays_at_its_design_rate(paper: Robot) -> None:
    # Start the estimate 0.1 rad off (v̂0 = v0). With ε = q̇ − v̂ the errors obey ė = ε − L_p e,
    # ε̇ = −L_v e (up to the Coriolis difference, second order in the error), so
    # ë + 2ω ė + ω² e = 0 with ė(0) = −2ω e0: e(t) = e0 (1 − ωt) e^{−ωt}.
    omega = 30.0
    obs = ModelBasedObserver(paper, L_p=2 * omega, L_v=omega**2)
    q_hat0 = np.array([0.1, 0.1])
    res = simulate(
        paper, ExponentialApproach([0.0, 0.0], [0.5, 0.5], 2.0), None, obs, t_final=0.5, q_hat0=q_hat0, output_dt=0.01
    )
    e = res.q - res.q_hat
    t = res.t[:, None]
    linear = (-q_hat0) * (1 - omega * t) * np.exp(-omega * t)
    assert np.max(np.abs(e - linear)) < 2e-2 * np.max(np.abs(q_hat0))  # measured 1.0e-2: O(e0²) terms
    assert np.linalg.norm(e[-1]) < 1e-4


def test_dirty_derivative_has_the_first_order_low_pass_response(paper: Robot) -> None:
    # For q(t) = A sin(ωt) fed to the filter, the steady-state estimate is the derivative
    # through B/(s + B): amplitude A ω B/√(B² + ω²), phase lag atan(ω/B).
    B, A, omega = 20.0, 0.3, 3.0
    obs = DirtyDerivativeObserver(paper, bandwidth=B)
    dt, n = 1e-4, 60000
    state = obs.initial_state(np.zeros(2))
    ref = Reference(np.zeros(2), np.zeros(2), np.zeros(2))
    est = np.empty(n)
    for k in range(n):
        q = np.full(2, A * np.sin(omega * k * dt))
        est[k] = obs.velocity(k * dt, q, ref, state)[0]
        state = obs.step(k * dt, q, ref, state, np.zeros(2), dt, ref)
    t = np.arange(n) * dt
    gain, lag = B / np.hypot(B, omega), np.arctan2(omega, B)
    expected = A * omega * gain * np.cos(omega * t - lag)
    tail = t > 3.0  # ≫ the filter's time constant 1/B
    assert np.max(np.abs(est[tail] - expected[tail])) < 2e-3 * A * omega


def test_pd_gravity_regulates_to_a_constant_target(paper: Robot) -> None:
    # Gravity compensation makes the target an equilibrium: z1 → 0 for a constant reference.
    target = ExponentialApproach([0.4, 0.4], [0.4, 0.4], 1.0)  # constant 0.4 rad on both joints
    res = simulate(paper, target, PDGravityController(paper, 200.0, 30.0), t_final=5.0)
    assert np.linalg.norm(res.tracking_error[-1]) < 1e-6


def test_torque_limits_are_respected_and_default_to_the_urdf(paper: Robot) -> None:
    limited = TorqueLimited(BacksteppingController(paper), [40.0, 15.0])
    res = simulate(paper, paper_case(2), limited, t_final=2.0, q0=[0.3, 0.3])
    assert np.all(np.abs(res.tau) <= np.array([40.0, 15.0]) + 1e-12)
    assert np.isclose(np.abs(res.tau[:, 0]).max(), 40.0)  # the limit is actually reached
    np.testing.assert_array_equal(TorqueLimited(BacksteppingController(paper)).limits, paper.effort_limits)


def test_bad_settings_are_refused(paper: Robot) -> None:
    with pytest.raises(ConfigError, match="torque limits must be positive"):
        TorqueLimited(BacksteppingController(paper), [40.0, 0.0])
    with pytest.raises(GainError, match="K_p must be positive definite"):
        ComputedTorqueController(paper, K_p=-1.0)
    with pytest.raises(GainError, match="bandwidth"):
        DirtyDerivativeObserver(paper, bandwidth=[1.0, 2.0, 3.0])
