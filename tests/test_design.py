"""Gain design from the sufficient conditions, checked by hand and in closed-loop simulation.

The designed gains are checked three ways: the three inequalities evaluated here from their
formulas, convergence of the simulated closed loop, and the Lyapunov function V (eq. 16)
decreasing along simulated runs that start inside the certified level set V < V0_max (which is
what the certificate claims). The empirical region helper is checked on the same design.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from armtrack.analysis import (
    check_conditions,
    design_gains,
    empirical_region,
    error_coordinates,
    initial_state_from_errors,
    lyapunov_V,
    robot_constants,
)
from armtrack.errors import ConditionError, ConfigError
from armtrack.models import closed_form as cf
from armtrack.robot import Robot
from armtrack.trajectories import paper_case

# on one worker (`make test` distributes with --dist loadgroup, one test at a time otherwise):
# the design is computed once (its module fixtures), not once per worker
pytestmark = pytest.mark.xdist_group("design")

T_FINAL = 3.0
TOL = dict(rtol=1e-9, atol=1e-9)


@pytest.fixture(scope="module")
def constants(paper: Robot):
    return robot_constants(paper, samples=500)


@pytest.fixture(scope="module")
def documented_V0() -> float:
    M0 = cf.mass_matrix(np.zeros(2))
    return 1.25**2 * float(M0.sum())  # z1 = 0, z2 = q̃̇ = −1.25 (1, 1) at q = 0


@pytest.fixture(scope="module")
def design(paper: Robot, constants, documented_V0: float):
    return design_gains(paper, paper_case(1), documented_V0, t_final=T_FINAL, constants=constants)


def test_designed_gains_satisfy_the_conditions_by_hand(design, constants, documented_V0: float) -> None:
    lam, k, ell = design.Lambda1.eigmin, design.K1.eigmin, design.L_d.eigmin
    assert design.Lambda1.eigmax == lam and design.K1.eigmax == k  # scalar multiples of I
    m_m, m_M, c_M = constants.m_m, constants.m_M, constants.c_M
    v_M, V0 = 1.25 * math.sqrt(2.0), documented_V0
    S = math.sqrt(V0 / (k / 2)) + 2 * math.sqrt(V0 / (m_m / 2))
    eta = m_M * lam**2
    assert lam > 1
    assert k > m_M * lam + eta**2 / 2 + c_M * v_M + S
    assert m_m * ell > k + 0.5 + c_M * v_M + S
    # the same through check_conditions, and the certificate carried by the design
    c = check_conditions(constants, design.Lambda1, design.K1, design.L_d, v_M, V0)
    assert c.certified and all(m > 0 for m in c.margins)
    assert design.certificate.certified
    np.testing.assert_allclose(design.certificate.V0, V0, rtol=1e-12)
    assert design.certificate.max_certified_V0 > V0
    # k is the safety factor times the root of condition 2 (margin 0 there)
    at_root = check_conditions(constants, lam, design.k_root, 1e9, v_M, V0)
    assert at_root.margins[1] == pytest.approx(0.0, abs=1e-8 * design.k_root)
    assert k == pytest.approx(design.safety * design.k_root, rel=1e-14)


def test_designed_gains_converge_in_simulation(design) -> None:
    res = design.simulate(**TOL)  # documented initial state, 3 s, continuous
    z1 = np.linalg.norm(res.tracking_error, axis=1)
    assert z1[-1] < 2e-3 and z1[-1] < 0.02 * z1.max()
    assert np.linalg.norm(res.velocity_error[-1]) < 1e-4
    # exponential: the fitted rate is close to λ = 1.5 (the slow z1 mode ż1 = −Λ1 z1 + z2)
    assert res.metrics(settle_time=1.0).convergence_rate == pytest.approx(1.5, rel=0.1)


def test_v_decreases_inside_the_certified_region(paper: Robot, design) -> None:
    traj = paper_case(1)
    rng = np.random.default_rng(8)
    v0_max = design.certificate.max_certified_V0
    for _ in range(2):
        u = rng.normal(size=6)
        u *= 2.5 / np.linalg.norm(u)
        q0, v0, qh0 = initial_state_from_errors(paper, traj, design.gains, *np.split(u, 3))
        V0 = lyapunov_V(paper, traj, design.Lambda1, design.L_d, q0, v0, qh0)
        assert 0.1 * v0_max < V0 < v0_max
        res = design.simulate(q0=q0, v0=v0, q_hat0=qh0, output_dt=0.02, **TOL)
        V = np.array(
            [lyapunov_V(paper, traj, design.Lambda1, design.L_d, res.q[i], res.v[i], res.q_hat[i], res.t[i])
             for i in range(res.t.size)]
        )  # fmt: skip
        assert V[0] == pytest.approx(V0, rel=1e-9)
        assert np.all(np.diff(V) < 0.0), "V must decrease along the run (V̇ < 0 in the certified region)"
        assert V[-1] < 1e-3 * V0


def test_radius_on_the_errors_is_converted(paper: Robot, constants) -> None:
    d = design_gains(paper, paper_case(1), 2.0, radius_kind="errors", t_final=T_FINAL, constants=constants)
    assert d.V0_bound == pytest.approx(0.5 * max(1.0, constants.m_M) * 2.0**2, rel=1e-14)
    assert d.certificate.certified
    assert "‖(z1, z2, q̃̇)‖ ≤ 2" in d.report()


def test_empirical_region_round_trip_and_outcome(paper: Robot, design) -> None:
    traj = paper_case(1)
    rng = np.random.default_rng(2)
    z1, z2, qt = rng.normal(size=2), rng.normal(size=2), rng.normal(size=2)
    q0, v0, qh0 = initial_state_from_errors(paper, traj, design.gains, z1, z2, qt)
    back = error_coordinates(paper, traj, design.Lambda1, design.L_d, q0, v0, qh0)
    for a, b in zip(back, (z1, z2, qt), strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-12)
    emp = empirical_region(paper, traj, design, distances=[1.0], samples_per_distance=2, t_final=T_FINAL,
                           progress=False, tol=0.05, **TOL)  # fmt: skip
    assert emp.V0.shape == (1, 2) and emp.converged.all() and emp.fraction.tolist() == [1.0]
    assert emp.V0.max() < design.certificate.max_certified_V0
    assert emp.largest_V0_all_converged == pytest.approx(emp.V0.max())
    assert emp.to_dict()["fraction_converged"] == [1.0]


def test_infeasible_requests_say_why(paper: Robot, constants, documented_V0: float) -> None:
    traj = paper_case(1)
    with pytest.raises(ConditionError, match="condition 1 needs λ_m > 1"):
        design_gains(paper, traj, documented_V0, Lambda1=1.0, constants=constants)
    with pytest.raises(ConditionError, match="no gains with K1, L_d ≤ 500 satisfy the conditions"):
        design_gains(paper, traj, documented_V0, max_gain=500.0, constants=constants)
    with pytest.raises(ConditionError, match=r"unstable .*it needs a rate ≥"):
        design_gains(paper, traj, documented_V0, rate=300.0, constants=constants)
    with pytest.raises(ConfigError, match="radius must be a finite number > 0"):
        design_gains(paper, traj, -1.0, constants=constants)
    with pytest.raises(ConfigError, match="radius_kind must be one of"):
        design_gains(paper, traj, 1.0, radius_kind="ball", constants=constants)
    with pytest.raises(ConfigError, match="safety must be a number > 1"):
        design_gains(paper, traj, 1.0, safety=1.0, constants=constants)
    with pytest.raises(ConfigError, match=r"Lambda1 must be λ of Λ1 = λ I \(1/s\) \(a number\), got str 'two'"):
        design_gains(paper, traj, 1.0, Lambda1="two", constants=constants)
    with pytest.raises(ConfigError, match="rate must be a positive frequency in Hz, got 0"):
        design_gains(paper, traj, 1.0, rate=0, constants=constants)
    with pytest.raises(ConfigError, match="either constants or a region"):
        design_gains(paper, traj, 1.0, constants=constants, region=([-1.0, -1.0], [1.0, 1.0]))
