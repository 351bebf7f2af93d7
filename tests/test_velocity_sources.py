"""The velocity sources and the passivity controller beside the paper's, each against closed-form
error dynamics derived by hand here (a double integrator q̈ = a, or a unit-mass slider)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from armtrack import Robot, simulate
from armtrack.errors import ConfigError
from armtrack.parts.controllers import BacksteppingController, SlotineLiController
from armtrack.parts.observers import (
    BackwardDifferenceObserver,
    HighGainObserver,
    KalmanVelocityObserver,
    LinearVelocityObserver,
    TrueVelocity,
)
from armtrack.parts.observers.kalman import encoder_variance, steady_state_gain
from armtrack.reference import Reference
from armtrack.trajectories import ExponentialApproach, paper_case

REST = Reference(np.zeros(2), np.zeros(2), np.zeros(2))

SLIDER_URDF = """<?xml version="1.0"?>
<robot name="slider">
  <link name="base"/>
  <link name="cart">
    <inertial><origin xyz="0 0 0"/><mass value="{m}"/>
      <inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
  </link>
  <joint name="x" type="prismatic">
    <parent link="base"/><child link="cart"/><axis xyz="1 0 0"/>
    <limit effort="1000" velocity="50" lower="-10" upper="10"/>
  </joint>
</robot>
"""


@pytest.fixture(scope="module")
def arm(paper: Robot) -> Robot:
    """The paper arm (conftest's session fixture ``paper``)."""
    return paper


def _drive(obs, q_of_t, h: float, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Run an observer's sampled rule on the exact samples q(kh) (both joints alike); return
    the times and the estimates of joint 1."""
    state = obs.initial_state(np.full(2, q_of_t(0.0)))
    est = np.empty(n)
    for k in range(n):
        q = np.full(2, q_of_t(k * h))
        est[k] = obs.velocity(k * h, q, REST, state)[0]
        state = obs.step(k * h, q, REST, state, np.zeros(2), h, REST)
    return np.arange(n) * h, est


# ------------------------------------------------------------------ backward difference
def test_backward_difference_lags_a_constant_acceleration_by_half_a_sample(arm: Robot) -> None:
    # q = a t²/2: (q_k − q_{k−1})/h = a (k − ½) h, so q̇ − q̂̇ = a h / 2 exactly from k = 1 on.
    a, h = 3.0, 1e-3
    t, est = _drive(BackwardDifferenceObserver(arm, rate=1 / h), lambda t: 0.5 * a * t * t, h, 50)
    np.testing.assert_allclose(a * t[1:] - est[1:], a * h / 2, rtol=1e-6)


def test_backward_difference_is_sampled_only_and_at_its_own_rate(arm: Robot) -> None:
    obs = BackwardDifferenceObserver(arm, rate=1000.0)
    with pytest.raises(ConfigError, match="mode='sampled'"):
        simulate(arm, paper_case(2), None, obs, t_final=0.1)
    with pytest.raises(ConfigError, match=r"built for the period h = 0\.001 s"):
        simulate(arm, paper_case(2), None, obs, mode="sampled", rate=500.0, t_final=0.1, check_stability=False)
    with pytest.raises(ConfigError, match="rate must be a positive"):
        BackwardDifferenceObserver(arm, rate=-1.0)


# ------------------------------------------------------------------ Kalman filter
def _riccati_by_iteration(h: float, qa: float, r: float) -> tuple[float, float]:
    """The steady-state gain by iterating the Kalman recursion to its fixed point (plain numpy)."""
    F = np.array([[1.0, h], [0.0, 1.0]])
    Q = qa * np.array([[h**3 / 3, h**2 / 2], [h**2 / 2, h]])
    P = np.eye(2)
    for _ in range(100000):
        K = P[:, 0] / (P[0, 0] + r)
        P_post = P - np.outer(K, P[0, :])
        P_new = F @ P_post @ F.T + Q
        if np.max(np.abs(P_new - P)) <= 1e-15 * np.max(np.abs(P_new)):
            P = P_new
            break
        P = P_new
    K = P[:, 0] / (P[0, 0] + r)
    return float(K[0]), float(K[1])


@pytest.mark.parametrize(("h", "qa", "r"), [(1e-3, 1e2, 1e-8), (1e-2, 5.0, 1e-6), (1e-3, 1e-1, 3e-7)])
def test_kalman_gain_solves_the_riccati_recursion(h: float, qa: float, r: float) -> None:
    np.testing.assert_allclose(steady_state_gain(h, qa, r), _riccati_by_iteration(h, qa, r), rtol=1e-6)


def test_kalman_tends_to_the_kalman_bucy_filter_with_its_closed_form_poles(arm: Robot) -> None:
    # Continuous WNA model, measurement density R h: the Riccati solution gives the gains
    # (√2 ω, ω²), ω = (q_a / (R h))^¼, so per sample K_q ≈ √2 ω h and K_v ≈ ω² h.
    omega, rate = 40.0, 1e5
    obs = KalmanVelocityObserver.with_bandwidth(arm, rate, omega, measurement_variance=2e-8)
    h = 1 / rate
    np.testing.assert_allclose(obs.K_q, np.sqrt(2) * omega * h, rtol=2e-3)
    np.testing.assert_allclose(obs.K_v, omega**2 * h, rtol=2e-3)
    np.testing.assert_allclose(obs.accel_density, omega**4 * 2e-8 * h)


def test_kalman_steady_lag_under_constant_acceleration_is_the_alpha_beta_value(arm: Robot) -> None:
    # With α = K_q, β = K_v h, the prior error (p, v) of q = a t²/2 is a fixed point of
    # ε⁻ ← F (I − K H) ε⁻ + (a h²/2, a h): p = a h²/β, and the posterior velocity error is
    # q̇ − q̂̇ = a h (α/β − ½)  (solved by hand from the two components).
    h, a = 1e-3, 2.0
    obs = KalmanVelocityObserver(arm, 1 / h, accel_density=1e3, measurement_variance=1e-8)
    alpha, beta = _riccati_by_iteration(h, 1e3, 1e-8)
    beta *= h
    t, est = _drive(obs, lambda t: 0.5 * a * t * t, h, 4000)
    np.testing.assert_allclose(a * t[-1] - est[-1], a * h * (alpha / beta - 0.5), rtol=1e-6)


def test_kalman_refuses_bad_noise_and_the_continuous_mode(arm: Robot) -> None:
    with pytest.raises(ConfigError, match="measurement_variance must be > 0"):
        KalmanVelocityObserver(arm, 1000.0, 1.0, 0.0)
    with pytest.raises(ConfigError, match="discrete-time filter"):
        simulate(arm, paper_case(2), None, KalmanVelocityObserver.with_bandwidth(arm, 1000.0, 30.0), t_final=0.1)
    assert encoder_variance(2 * np.pi / 2**14, 1e-4) == pytest.approx((2 * np.pi / 2**14) ** 2 / 12 + 1e-8)


# ------------------------------------------------------------------ high-gain observer
def test_high_gain_transient_is_the_double_pole_solution(arm: Robot) -> None:
    # q ≡ 0, α = (2, 1): ẽ₁ = −x̂₁ obeys a double pole at −1/ε:
    # ẽ₁(t) = (ẽ₁₀ + (ẽ₂₀ − ẽ₁₀/ε) t) e^{−t/ε} (from ẽ₁(0) and ẽ̇₁(0) = ẽ₂₀ − 2ẽ₁₀/ε);
    # the ZOH rule is exact for a held measurement.
    eps, h = 0.02, 1e-3
    obs = HighGainObserver(arm, epsilon=eps)
    state = np.array([0.1, 0.1, -0.5, -0.5])  # x̂₁ = 0.1, x̂₂ = −0.5 → ẽ₁₀ = −0.1, ẽ₂₀ = 0.5
    t = np.arange(200) * h
    e1 = np.empty(200)
    for k in range(200):
        e1[k] = -obs.position(state)[0]
        state = obs.step(t[k], np.zeros(2), REST, state, np.zeros(2), h, REST)
    expected = (-0.1 + (0.5 + 0.1 / eps) * t) * np.exp(-t / eps)
    np.testing.assert_allclose(e1, expected, atol=1e-12)


def test_high_gain_steady_error_under_constant_acceleration(arm: Robot) -> None:
    # Steady state of ė₁ = e₂ − (α₁/ε) e₁, ė₂ = a − (α₂/ε²) e₁: e₂ = a ε α₁/α₂.
    eps, a, h = 0.01, 4.0, 1e-5
    obs = HighGainObserver(arm, epsilon=eps, alpha=(3.0, 2.0))
    t, est = _drive(obs, lambda t: 0.5 * a * t * t, h, 30000)
    assert a * t[-1] - est[-1] == pytest.approx(a * eps * 3.0 / 2.0, rel=2e-3)  # ZOH: O(h/ε) = 1e-3


def test_high_gain_refuses_a_non_hurwitz_polynomial(arm: Robot) -> None:
    with pytest.raises(ConfigError, match="must be Hurwitz"):
        HighGainObserver(arm, epsilon=0.01, alpha=(1.0, -1.0))
    with pytest.raises(ConfigError, match="epsilon must be a positive time"):
        HighGainObserver(arm, epsilon=0.0)


# ------------------------------------------------------------------ true velocity
def test_true_velocity_is_the_plant_velocity(arm: Robot) -> None:
    res = simulate(arm, paper_case(2), BacksteppingController(arm), TrueVelocity(arm), t_final=2.0, q0=[0.2, -0.1])
    np.testing.assert_array_equal(res.v_hat, res.v)
    with pytest.raises(ConfigError, match="plant_velocity=None"):
        TrueVelocity(arm).velocity(0.0, np.zeros(2), REST, np.zeros(2))


# ------------------------------------------------------------------ Slotine–Li
def test_slotine_li_with_the_paper_observer_on_a_slider_is_the_linear_solution(tmp_path: Path) -> None:
    # One prismatic joint of mass m, no gravity along it: M = m, C = 0, G = 0. With q_d ≡ 0:
    #   q̂̇ = L (q − q̂),  τ = −m Λ q̂̇ − K_D (q̂̇ + Λ q),  m q̈ = τ,
    # so x = (q, q̇, q̂) obeys ẋ = A x with the A written out below.
    m, lam, kd, L = 2.0, 3.0, 10.0, 25.0
    path = tmp_path / "slider.urdf"
    path.write_text(SLIDER_URDF.format(m=m))
    slider = Robot.from_urdf(path)
    hold = ExponentialApproach([0.0], [0.0], 1.0)
    ctrl, obs = SlotineLiController(slider, lam, kd), LinearVelocityObserver(slider, L)
    res = simulate(slider, hold, ctrl, obs, t_final=2.0, q0=[0.3], v0=[0.0], q_hat0=[0.0], output_dt=0.01)
    g = (m * lam + kd) * L / m
    A = np.array([[0.0, 1.0, 0.0], [-g - kd * lam / m, 0.0, g], [L, 0.0, -L]])
    x0 = np.array([0.3, 0.0, 0.0])
    expected = np.array([expm(A * t) @ x0 for t in res.t])
    np.testing.assert_allclose(res.q[:, 0], expected[:, 0], atol=1e-8)
    np.testing.assert_allclose(res.v[:, 0], expected[:, 1], atol=1e-7)


@pytest.mark.parametrize("name", ["backward_difference", "kalman", "high_gain"])
def test_per_run_forms_give_the_plain_rules_numbers(arm: Robot, name: str) -> None:
    # the lean per-run form (nq == nv) against the plain velocity/step through the default wrapper
    from armtrack.parts.observers.base import ObserverRun

    h = 1e-3
    obs = {
        "backward_difference": BackwardDifferenceObserver(arm, rate=1 / h),
        "kalman": KalmanVelocityObserver.with_bandwidth(arm, 1 / h, 200.0),
        "high_gain": HighGainObserver(arm, epsilon=0.01),
    }[name]
    lean, plain = obs.start(np.array([0.1, -0.2]), h), ObserverRun(obs, obs.initial_state(np.array([0.1, -0.2])), h)
    assert type(lean) is not ObserverRun
    rng = np.random.default_rng(3)
    for k in range(300):
        y = np.array([0.1 + 0.3 * np.sin(2 * k * h), -0.2 + 0.1 * k * h]) + 1e-4 * rng.standard_normal(2)
        v1, v2 = lean.velocity(k * h, y, REST), plain.velocity(k * h, y, REST)
        np.testing.assert_allclose(v1, v2, rtol=1e-12, atol=1e-12)
        lean.advance(k * h, y, REST, np.zeros(2), REST, v1)
        plain.advance(k * h, y, REST, np.zeros(2), REST, v2)
    np.testing.assert_allclose(lean.position(), plain.position(), rtol=1e-12, atol=1e-12)


def test_new_components_are_reachable_from_an_experiment_file(tmp_path: Path) -> None:
    # one registry line each; the sampled-data filters get their rate from [simulation]
    import json

    from armtrack.cli import main

    for controller, observer in (("slotine_li", "backward_difference"), ("backstepping", "true_velocity")):
        f = tmp_path / f"{observer}.toml"
        f.write_text(
            '[robot]\nexample = "paper_arm"\n[trajectory]\nfamily = "paper2"\n'
            f'[controller]\ntype = "{controller}"\n[observer]\ntype = "{observer}"\n'
            '[simulation]\nmode = "sampled"\nrate = 500.0\nt_final = 1.0\n'
        )
        assert main(["run", str(f), "--out", str(tmp_path / observer)]) == 0
        info = json.loads((tmp_path / observer / "summary.json").read_text())
        assert observer.split("_")[0] in json.dumps(info).lower()
