"""The sampled-loop spectral check against the sampled simulation it is meant to predict.

* the linearised one-period map J, iterated, reproduces simulate()'s sampled run from a small
  perturbation of a constant reference (an exact equilibrium of the sampled loop);
* the stable/unstable verdict matches simulation on the paper arm (K1 raised to 400 so that
  the boundary, about 1.8 kHz, lies between 1 and 4 kHz) and on the Panda with the paper's
  gains at 1 kHz (diverges) and 4 kHz (stable).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from armtrack.analysis import (
    SampledLoopWarning,
    one_period_jacobian,
    sampled_loop_check,
    warn_if_unstable,
)
from armtrack.errors import ConfigError, DivergenceError
from armtrack.parts.controllers import BacksteppingController, Controller
from armtrack.parts.observers import LinearVelocityObserver
from armtrack.robot import Robot
from armtrack.simulation import simulate
from armtrack.trajectories import ExponentialApproach, Sinusoid

POSTURE = np.array([0.3, 0.6])
PERTURBATION = 0.01  # rad, added to every joint of q0


def _panda_reference(panda: Robot) -> Sinusoid:
    return Sinusoid(offset=panda.to_coordinates(panda.reference_configuration()), amplitude=0.2, frequency=0.2)


def _growth(robot: Robot, traj, ctrl, obs, rate: float, t_final: float) -> float:
    """‖z1‖ at the end over ‖z1‖ at the start of a sampled run from q_d(0) + PERTURBATION (inf if diverged)."""
    th0, v0, _ = traj.evaluate(0.0)
    try:
        # check_stability=False: the simulation is the independent judge of the prediction
        res = simulate(robot, traj, ctrl, obs, mode="sampled", rate=rate, t_final=t_final, q0=th0 + PERTURBATION,
                       v0=v0, check_stability=False)  # fmt: skip
    except DivergenceError:
        return np.inf
    z1 = np.linalg.norm(res.tracking_error, axis=1)
    return float(z1[-1] / z1[0])


@pytest.mark.parametrize("rate", [1000.0, 4000.0])
def test_jacobian_reproduces_the_sampled_simulation(paper: Robot, rate: float) -> None:
    const = ExponentialApproach(start=POSTURE, target=POSTURE, rate=1.0)  # q_d constant
    ctrl, obs = BacksteppingController(paper, 2.0, 400.0), LinearVelocityObserver(paper, 30.0)
    J = one_period_jacobian(paper, ctrl, obs, const, 0.0, rate)
    E0 = np.array([1e-6, -2e-6, 0.0, 0.0, 3e-6, 1e-6])  # (q − q_d, q̇, q̂ − q_d)
    n_steps = 200
    res = simulate(paper, const, ctrl, obs, mode="sampled", rate=rate, t_final=n_steps / rate, q0=POSTURE + E0[:2],
                   v0=E0[2:4], q_hat0=POSTURE + E0[4:], check_stability=False)  # fmt: skip
    E_sim = np.concatenate([res.q[n_steps] - POSTURE, res.v[n_steps], res.q_hat[n_steps] - POSTURE])
    E_lin = np.linalg.matrix_power(J, n_steps) @ E0
    # the map is smooth: the linearisation error is O(‖E‖) relative
    assert np.linalg.norm(E_lin - E_sim) <= 1e-4 * np.linalg.norm(E_sim)


def test_paper_arm_verdict_matches_simulation(paper: Robot) -> None:
    traj = Sinusoid(offset=POSTURE, amplitude=0.05, frequency=0.2)
    ctrl, obs = BacksteppingController(paper, 2.0, 400.0), LinearVelocityObserver(paper, 30.0)
    slow = sampled_loop_check(paper, traj, 2.0, 400.0, 30.0, 1000.0, t_final=2.0)
    fast = sampled_loop_check(paper, traj, 2.0, 400.0, 30.0, 4000.0, t_final=2.0, find_h_max=False)
    assert slow.rho > 1.0 and slow.unstable_everywhere and not slow.stable
    assert fast.rho < 1.0 and fast.stable
    assert 1000.0 < slow.rate_min < 4000.0  # the predicted boundary lies between the two rates
    assert _growth(paper, traj, ctrl, obs, 1000.0, 2.0) > 10.0  # the errors grow
    assert _growth(paper, traj, ctrl, obs, 4000.0, 2.0) < 0.1  # the errors decay
    # h_max is a boundary: just above the smallest stable rate ρ < 1, just below ρ ≥ 1
    above = sampled_loop_check(paper, traj, 2.0, 400.0, 30.0, 1.01 * slow.rate_min, t_final=2.0, find_h_max=False)
    below = sampled_loop_check(paper, traj, 2.0, 400.0, 30.0, 0.99 * slow.rate_min, t_final=2.0, find_h_max=False)
    assert above.stable and not below.stable


def test_panda_paper_gains_diverge_at_1khz_not_at_4khz(panda: Robot) -> None:
    traj = _panda_reference(panda)
    ctrl, obs = BacksteppingController(panda), LinearVelocityObserver(panda)
    slow = sampled_loop_check(panda, traj, rate=1000.0, t_final=2.0)
    fast = sampled_loop_check(panda, traj, rate=4000.0, t_final=2.0, find_h_max=False)
    assert slow.unstable_everywhere and slow.rho > 1.0
    assert fast.stable and fast.rho < 1.0
    assert 1000.0 < slow.rate_min < 4000.0
    assert _growth(panda, traj, ctrl, obs, 1000.0, 2.0) == np.inf  # DivergenceError
    assert _growth(panda, traj, ctrl, obs, 4000.0, 2.0) < 0.1


def test_exact_observer_rule_removes_the_euler_limit(paper: Robot) -> None:
    # L_d h = 3 > 2: the forward-Euler rule of eq. (15) alone is unstable, the exact rule is not
    traj = Sinusoid(offset=POSTURE, amplitude=0.05, frequency=0.2)
    euler = sampled_loop_check(paper, traj, 2.0, 30.0, 3000.0, 1000.0, find_h_max=False)
    exact = sampled_loop_check(paper, traj, 2.0, 30.0, 3000.0, 1000.0, discretization="exact", find_h_max=False)
    assert euler.rho > 1.0 and exact.rho < 1.0
    ctrl = BacksteppingController(paper, 2.0, 30.0)
    assert _growth(paper, traj, ctrl, LinearVelocityObserver(paper, 3000.0), 1000.0, 1.0) > 10.0
    assert _growth(paper, traj, ctrl, LinearVelocityObserver(paper, 3000.0, discretization="exact"), 1000.0, 3.0) < 0.5


def test_warn_if_unstable(panda: Robot) -> None:
    traj = _panda_reference(panda)
    ctrl, obs = BacksteppingController(panda), LinearVelocityObserver(panda)
    with pytest.warns(SampledLoopWarning, match=r"UNSTABLE at 1000 Hz.*ρ = 1\.0\d+ ≥ 1.*largest stable rate"):
        check = warn_if_unstable(panda, ctrl, obs, traj, 1000.0, t_final=2.0)
    assert check is not None and not check.stable and check.rate_min > 1000.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert warn_if_unstable(panda, ctrl, obs, traj, 4000.0, t_final=2.0).stable

    class Hold(Controller):  # any other torque law is not checked
        def torque(self, t, q, v_hat, ref):
            return np.zeros(panda.nv)

    assert warn_if_unstable(panda, Hold(), obs, traj, 1000.0) is None


def test_summary_and_errors(paper: Robot) -> None:
    traj = Sinusoid(offset=POSTURE, amplitude=0.05, frequency=0.2)
    check = sampled_loop_check(paper, traj, 2.0, 400.0, 30.0, 1000.0, t_final=2.0)
    text = check.summary()
    assert "spectral radius ρ" in text and "UNSTABLE" in text and "largest stable period h_max" in text
    assert check.to_dict()["rate_min"] == pytest.approx(1.0 / check.h_max)
    with pytest.raises(ConfigError, match="rate must be a positive frequency"):
        sampled_loop_check(paper, traj, rate=0.0)
    with pytest.raises(ConfigError, match="t_lin must be one or more finite times"):
        sampled_loop_check(paper, traj, rate=1000.0, t_lin=[np.nan])
    with pytest.raises(ConfigError, match=r"rate must be a positive frequency in Hz \(a number\), got str '1kHz'"):
        sampled_loop_check(paper, traj, rate="1kHz")
    ctrl, obs = BacksteppingController(paper), LinearVelocityObserver(paper)
    with pytest.raises(ConfigError, match="substeps must be a positive integer, got 0"):
        one_period_jacobian(paper, ctrl, obs, traj, 0.0, 1000.0, substeps=0)
    with pytest.raises(ConfigError, match="rate must be a positive frequency in Hz, got -1"):
        one_period_jacobian(paper, ctrl, obs, traj, 0.0, -1)
