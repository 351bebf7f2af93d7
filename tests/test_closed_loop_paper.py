"""The paper's closed loop (eqs. 1, 14, 15), end to end.

``simulate`` is checked against an independent plain-numpy implementation written here from the
paper's equations and :mod:`armtrack.models.closed_form` (M, C, G of the paper's arm); it does not
use armtrack's controller, observer, trajectories or simulator. Then: convergence of both cases,
the sampled loop's first-order gap to the continuous one, a 7-joint arm, divergence reporting and
input validation.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from armtrack import BacksteppingController, LinearVelocityObserver, Robot, simulate
from armtrack.analysis.sampled import SampledLoopWarning
from armtrack.errors import ConfigError, DivergenceError, GainError, ShapeError, TrajectoryError
from armtrack.models import closed_form as cf
from armtrack.trajectories import Sinusoid, paper_case

# on one worker (`make test` distributes with --dist loadgroup, one test at a time otherwise):
# the two closed loops run once (their module fixtures), not once per worker
pytestmark = pytest.mark.xdist_group("closed_loop_paper")

T_FINAL = 10.0
SETTLE = 5.0
# the paper's Section 5 gains, written out
LAMBDA1, K1, L_D = 2.0 * np.eye(2), 30.0 * np.eye(2), 30.0 * np.eye(2)


def _reference(case: int, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """q_d, q̇_d, q̈_d of the paper's cases, for both joints."""
    if case == 1:  # q_d = 1.25 − 1.25 e^(−t)
        e = np.exp(-t)
        return np.full(2, 1.25 - 1.25 * e), np.full(2, 1.25 * e), np.full(2, -1.25 * e)
    s, c = np.sin(t), np.cos(t)  # q_d = sin t
    return np.full(2, s), np.full(2, c), np.full(2, -s)


def _closed_loop(case: int, t_eval: np.ndarray) -> np.ndarray:
    """Independent closed loop; state y = (q, q̇, q̂) ∈ R⁶, returns q at ``t_eval``, shape (T, 2).

    q̂̇ = q̇_d + L_d (q − q̂)                                               (15)
    τ  = M(q) q̈_d + C(q, q̂̇) q̇_r − z1 − K1 (q̂̇ − q̇_r) + G(q),  z1 = q − q_d,  q̇_r = q̇_d − Λ1 z1  (14)
    q̈  = M(q)⁻¹ (τ − C(q, q̇) q̇ − G(q))                                  (1)
    """

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        q, qdot, q_hat = y[:2], y[2:4], y[4:]
        qd, qd_dot, qd_ddot = _reference(case, t)
        v_hat = qd_dot + L_D @ (q - q_hat)
        z1 = q - qd
        v_r = qd_dot - LAMBDA1 @ z1
        tau = cf.mass_matrix(q) @ qd_ddot + cf.coriolis_matrix(q, v_hat) @ v_r - z1 - K1 @ (v_hat - v_r) + cf.gravity(q)
        qddot = np.linalg.solve(cf.mass_matrix(q), tau - cf.coriolis_matrix(q, qdot) @ qdot - cf.gravity(q))
        return np.concatenate([qdot, qddot, v_hat])

    sol = solve_ivp(rhs, (0.0, t_eval[-1]), np.zeros(6), method="DOP853", rtol=1e-11, atol=1e-11, t_eval=t_eval)
    assert sol.success, sol.message
    return sol.y[:2].T


@pytest.fixture(scope="module")
def continuous(paper: Robot) -> dict:
    return {case: simulate(paper, paper_case(case), t_final=T_FINAL, mode="continuous") for case in (1, 2)}


@pytest.fixture(scope="module")
def sampled(paper: Robot) -> dict:
    """Sampled runs of both cases at 1 kHz and 2 kHz."""
    return {
        (case, rate): simulate(paper, paper_case(case), t_final=T_FINAL, mode="sampled", rate=rate)
        for case in (1, 2)
        for rate in (1000.0, 2000.0)
    }


# ---------------------------------------------------------------------- continuous loop
@pytest.mark.parametrize("case", [1, 2])
def test_simulate_matches_independent_closed_loop(continuous: dict, case: int) -> None:
    res = continuous[case]
    assert res.t[-1] == pytest.approx(T_FINAL)
    q_ref = _closed_loop(case, res.t)
    assert np.abs(res.q - q_ref).max() < 1e-6


def _slow_rates_at_rest(q_rest: np.ndarray) -> np.ndarray:
    """Decay rates (1/s) of the two slowest modes of the closed loop linearised about rest at
    q = q̂ = q_d = q_rest (q̇ = q̇_d = q̈_d = 0): minus the real parts of the eigenvalues of the
    Jacobian of (q̇, q̈, q̂̇) by central differences, with eqs. (14), (15) and the closed form."""

    def rhs(y: np.ndarray) -> np.ndarray:
        q, qdot, q_hat = y[:2], y[2:4], y[4:]
        v_hat = L_D @ (q - q_hat)
        z1 = q - q_rest
        v_r = -LAMBDA1 @ z1
        tau = cf.coriolis_matrix(q, v_hat) @ v_r - z1 - K1 @ (v_hat - v_r) + cf.gravity(q)
        qddot = np.linalg.solve(cf.mass_matrix(q), tau - cf.coriolis_matrix(q, qdot) @ qdot - cf.gravity(q))
        return np.concatenate([qdot, qddot, v_hat])

    y0, h = np.concatenate([q_rest, np.zeros(2), q_rest]), 1e-6
    J = np.column_stack([(rhs(y0 + h * e) - rhs(y0 - h * e)) / (2 * h) for e in np.eye(6)])
    return np.sort(-np.linalg.eigvals(J).real)[:2]


@pytest.mark.parametrize("case", [1, 2])
def test_paper_cases_converge(continuous: dict, case: int) -> None:
    res = continuous[case]
    late = res.t >= SETTLE
    assert np.linalg.norm(res.tracking_error[late], axis=1).max() < 1e-4
    assert np.linalg.norm(res.velocity_error[late], axis=1).max() < 1e-3
    m = res.metrics(settle_time=SETTLE)
    if case == 1:
        # q_d → 1.25 rad: the decay is set by the two slow modes of the loop at rest there
        # (≈ 1.93 and 2.31 1/s; the other four decay at ≈ 14 1/s), so the fitted rate lies between
        slow = _slow_rates_at_rest(np.full(2, 1.25))
        assert slow[0] * 0.98 < m.convergence_rate < slow[1] * 1.02
    else:
        assert 1.8 < m.convergence_rate < 3.0  # near Λ1 = 2, the rate of ż1 = −Λ1 z1 + z2
    # the reference itself is the paper's, independently of armtrack's trajectories
    expected = np.array([_reference(case, t)[0] for t in res.t])
    np.testing.assert_allclose(res.q_ref, expected, rtol=0, atol=1e-12)


# ---------------------------------------------------------------------- sampled loop
@pytest.mark.parametrize("case", [1, 2])
def test_sampled_1khz_stays_close_to_continuous(continuous: dict, sampled: dict, case: int) -> None:
    cont, samp = continuous[case], sampled[(case, 1000.0)]
    np.testing.assert_allclose(samp.t, cont.t, rtol=0, atol=1e-9)  # both on the 1 ms grid
    assert np.abs(samp.q - cont.q).max() < 2e-3


@pytest.mark.parametrize("case", [1, 2])
def test_sampled_gap_is_first_order_in_the_period(continuous: dict, sampled: dict, case: int) -> None:
    """Halving the period h halves the gap to the continuous loop.

    Both approximations in the sampled loop are first order in h: the zero-order hold applies
    τ(tₖ) over [tₖ, tₖ + h), a torque error O(h) in each period, and the forward-Euler observer
    q̂ₖ₊₁ = q̂ₖ + h q̂̇ₖ has global error O(h). (The RK4 plant is fourth order and negligible.)
    With gap(h) = c₁ h + c₂ h² + …, gap(h)/gap(h/2) = 2 + O(h); measured: about 2.11 at 1 kHz
    for both cases. The band [1.8, 2.4] excludes zeroth order (ratio 1) and second order (4).
    """
    cont = continuous[case]
    gap_1k = np.abs(sampled[(case, 1000.0)].q - cont.q).max()
    gap_2k = np.abs(sampled[(case, 2000.0)].resample(1e-3).q - cont.q).max()
    assert 1.8 < gap_1k / gap_2k < 2.4


# ---------------------------------------------------------------------- a 7-joint arm
def _panda_reference(panda: Robot) -> tuple[Sinusoid, np.ndarray]:
    offset = panda.to_coordinates(panda.reference_configuration())
    traj = Sinusoid(offset=offset, amplitude=0.2, frequency=np.linspace(0.2, 0.5, panda.nv))
    return traj, offset


def test_panda_tracks_a_sinusoid_from_an_offset_start(panda: Robot) -> None:
    assert panda.nv == 7
    traj, offset = _panda_reference(panda)
    res = simulate(panda, traj, t_final=T_FINAL, q0=offset + 0.1)  # paper gains, continuous
    z1 = np.linalg.norm(res.tracking_error, axis=1)
    assert z1[0] == pytest.approx(0.1 * np.sqrt(7), rel=1e-9)  # the offset start
    assert z1[res.t >= SETTLE].max() < 1e-3


@pytest.mark.parametrize("rate", [200.0, 1000.0])
def test_sampled_panda_with_paper_gains_diverges(panda: Robot, rate: float) -> None:
    """K1 = 30 against the Panda's wrist inertia (~0.01 kg·m²) is far too stiff for these rates."""
    traj, offset = _panda_reference(panda)
    with (
        pytest.warns(SampledLoopWarning, match="predicted UNSTABLE"),  # predicted before it runs
        pytest.raises(DivergenceError, match="raise the rate, lower the gains") as info,
    ):
        simulate(panda, traj, t_final=T_FINAL, q0=offset + 0.1, mode="sampled", rate=rate)
    err = info.value
    assert 0.0 < err.time < T_FINAL
    assert err.joint in panda.joint_names
    assert str(err).startswith(f"simulation diverged at t = {err.time:.4g} s: joint '{err.joint}'")
    partial = err.partial
    assert len(partial.t) >= 2 and partial.joint_names == panda.joint_names
    np.testing.assert_allclose(np.diff(partial.t), 1.0 / rate, rtol=1e-9)
    assert err.time - 1.0 / rate - 1e-9 <= partial.t[-1] <= err.time
    assert np.all(np.isfinite(partial.q))


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("gains", "match"),
    [
        ({"Lambda1": [[2.0, 0.5], [0.0, 2.0]]}, "Lambda1 must be symmetric"),
        ({"K1": [[30.0, 0.0], [0.0, -1.0]]}, "K1 must be positive definite"),
        ({"K1": [30.0, 30.0, 30.0]}, "K1 as a vector needs 2 entries"),
        ({"Lambda1": np.full((3, 3), 1.0)}, "Lambda1 must be 2×2"),
        ({"Lambda1": [2.0, float("nan")]}, "Lambda1 contains NaN"),
    ],
)
def test_bad_controller_gains(paper: Robot, gains: dict, match: str) -> None:
    with pytest.raises(GainError, match=match):
        simulate(paper, paper_case(1), BacksteppingController(paper, **gains), t_final=1.0)


def test_bad_observer_gain(paper: Robot) -> None:
    with pytest.raises(GainError, match="L_d must be positive definite"):
        simulate(paper, paper_case(1), observer=LinearVelocityObserver(paper, L_d=[30.0, -30.0]), t_final=1.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"q0": [0.0, 0.0, 0.0]}, r"q0 must have shape \(2,\), got shape \(3,\)"),
        ({"v0": [0.0]}, r"v0 must have shape \(2,\), got shape \(1,\)"),
        ({"q_hat0": [[0.0, 0.0]]}, r"q_hat0 must have shape \(2,\), got shape \(1, 2\)"),
    ],
)
def test_bad_initial_state_shapes(paper: Robot, kwargs: dict, match: str) -> None:
    with pytest.raises(ShapeError, match=match):
        simulate(paper, paper_case(1), t_final=1.0, **kwargs)


def test_trajectory_with_wrong_joint_count(paper: Robot) -> None:
    with pytest.raises(TrajectoryError, match="trajectory has 3 joints but robot 'two_link_arm' has 2"):
        simulate(paper, paper_case(1, n=3), t_final=1.0)


def test_unknown_mode(paper: Robot) -> None:
    with pytest.raises(ConfigError, match=r"mode must be one of \('continuous', 'sampled'\), got 'foo'"):
        simulate(paper, paper_case(1), t_final=1.0, mode="foo")
