"""Structural identities of the dynamics (the paper's Properties 2–4) and of the Lie-group
operations, on the paper arm and on example-robot-data arms (Kinova has continuous joints).

Every expected value is a mathematical identity (symmetry, skew-symmetry, RNEA columns,
integrate/difference inverses), never a number produced by the code under test alone.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from armtrack.robot import Robot

ROBOTS: dict[str, Callable[[], Robot]] = {
    "paper": Robot.paper_arm,
    "panda": lambda: Robot.from_example("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"]),
    "ur5": lambda: Robot.from_example("ur5"),
    "kinova": lambda: Robot.from_example("kinova"),
    "z1": lambda: Robot.from_example("z1", locked_joints=["jointGripper"]),
    "xarm7": lambda: Robot.from_example("xarm7"),
}
# (nq, nv) by Robot.name (the paper arm is named after its URDF)
EXPECTED_DIMS = {
    "two_link_arm": (2, 2),
    "panda": (7, 7),
    "ur5": (6, 6),
    "kinova": (9, 6),
    "z1": (6, 6),
    "xarm7": (7, 7),
}
N_CONFIGS = 20
H = 1e-6  # central finite-difference step of Ṁ


@pytest.fixture(scope="module")
def robot_cache() -> dict[str, Robot]:
    """Loaded robots, shared by every test of this module (loading parses URDFs)."""
    return {}


@pytest.fixture(params=list(ROBOTS))
def robot(request: pytest.FixtureRequest, robot_cache: dict[str, Robot]) -> Robot:
    name = request.param
    if name not in robot_cache:
        robot_cache[name] = ROBOTS[name]()
    return robot_cache[name]


def _states(robot: Robot, seed: int, n: int = N_CONFIGS) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [(robot.random_configuration(rng), rng.uniform(-2.0, 2.0, robot.nv)) for _ in range(n)]


def test_dimensions(robot: Robot) -> None:
    nq, nv = EXPECTED_DIMS[robot.name]
    assert (robot.nq, robot.nv) == (nq, nv)
    assert len(robot.joint_names) == nv
    assert robot.has_continuous_joints == (nq != nv)


# ---------------------------------------------------------------------- Property 1: M SPD
def test_mass_matrix_symmetric_positive_definite(robot: Robot) -> None:
    for q, _ in _states(robot, 1):
        M = robot.mass_matrix(q)
        assert M.shape == (robot.nv, robot.nv)
        np.testing.assert_array_equal(M, M.T)
        eig = np.linalg.eigvalsh(M)
        assert eig.min() > 0.0, f"min eigenvalue {eig.min()} at q={q}"


def test_mass_matrix_equals_rnea_columns(robot: Robot) -> None:
    """M e_i = τ(q, 0, e_i) − G(q): the i-th column of M from inverse dynamics."""
    zero = np.zeros(robot.nv)
    for q, _ in _states(robot, 2):
        G = robot.gravity(q)
        cols = [robot.inverse_dynamics(q, zero, e) - G for e in np.eye(robot.nv)]
        M_rnea = np.column_stack(cols)
        M = robot.mass_matrix(q)
        np.testing.assert_allclose(M, M_rnea, rtol=0, atol=1e-12 * max(1.0, np.abs(G).max()))
        np.testing.assert_allclose(robot.gravity(q), robot.inverse_dynamics(q, zero, zero), rtol=1e-14, atol=1e-13)


# ---------------------------------------------------------------------- Property 2: Ṁ − 2C skew
def test_mdot_minus_2c_is_skew_symmetric(robot: Robot) -> None:
    for q, v in _states(robot, 3):
        Mdot = (robot.mass_matrix(robot.integrate(q, v, H)) - robot.mass_matrix(robot.integrate(q, v, -H))) / (2 * H)
        N = Mdot - 2.0 * robot.coriolis_matrix(q, v)
        # truncation O(h²) is negligible; round-off is ~ eps‖M‖/h ≈ 1e-10 ‖M‖
        tol = 1e-6 * np.linalg.norm(robot.mass_matrix(q)) * np.linalg.norm(v)
        assert np.abs(N + N.T).max() <= tol, f"‖N + Nᵀ‖ = {np.abs(N + N.T).max():.3e} > {tol:.3e}"
        # the same identity in the form Ṁ = C + Cᵀ
        C = robot.coriolis_matrix(q, v)
        assert np.abs(Mdot - C - C.T).max() <= tol


# ---------------------------------------------------------------------- Property 3: C(q,x)y = C(q,y)x
def test_coriolis_is_symmetric_in_its_velocity_arguments(robot: Robot) -> None:
    rng = np.random.default_rng(4)
    for q, _ in _states(robot, 5):
        x, y = rng.normal(size=robot.nv), rng.normal(size=robot.nv)
        lhs = robot.coriolis_matrix(q, x) @ y
        rhs = robot.coriolis_matrix(q, y) @ x
        np.testing.assert_allclose(lhs, rhs, rtol=1e-10, atol=1e-12 * max(1.0, np.abs(lhs).max()))
        # C is linear in q̇: C(q, 2x − 3y) = 2 C(q, x) − 3 C(q, y)
        np.testing.assert_allclose(
            robot.coriolis_matrix(q, 2 * x - 3 * y),
            2 * robot.coriolis_matrix(q, x) - 3 * robot.coriolis_matrix(q, y),
            rtol=1e-10,
            atol=1e-12,
        )


# ---------------------------------------------------------------------- eq. 1 consistency
def test_coriolis_and_gravity_make_inverse_dynamics(robot: Robot) -> None:
    zero = np.zeros(robot.nv)
    for q, v in _states(robot, 6):
        expected = robot.inverse_dynamics(q, v, zero)
        actual = robot.coriolis_matrix(q, v) @ v + robot.gravity(q)
        np.testing.assert_allclose(actual, expected, rtol=1e-11, atol=1e-11 * max(1.0, np.abs(expected).max()))


def test_full_equation_of_motion(robot: Robot) -> None:
    rng = np.random.default_rng(7)
    for q, v in _states(robot, 8):
        a = rng.normal(size=robot.nv)
        tau = robot.inverse_dynamics(q, v, a)
        expected = robot.mass_matrix(q) @ a + robot.coriolis_matrix(q, v) @ v + robot.gravity(q)
        np.testing.assert_allclose(tau, expected, rtol=1e-11, atol=1e-11 * max(1.0, np.abs(tau).max()))


def test_forward_dynamics_inverts_inverse_dynamics(robot: Robot) -> None:
    rng = np.random.default_rng(9)
    for q, v in _states(robot, 10):
        a = rng.normal(size=robot.nv)
        a_back = robot.forward_dynamics(q, v, robot.inverse_dynamics(q, v, a))
        cond = np.linalg.cond(robot.mass_matrix(q))
        np.testing.assert_allclose(a_back, a, rtol=0, atol=1e-13 * cond * max(1.0, np.abs(a).max()))


# ---------------------------------------------------------------------- configuration space
def test_difference_inverts_integrate(robot: Robot) -> None:
    rng = np.random.default_rng(11)
    for q, _ in _states(robot, 12):
        v = rng.uniform(-3.0, 3.0, robot.nv)  # |v| < π: no wrap-around on continuous joints
        for dt in (1e-3, 0.1, 1.0):
            q1 = robot.integrate(q, v, dt)
            assert q1.shape == (robot.nq,)
            np.testing.assert_allclose(robot.difference(q, q1), v * dt, rtol=0, atol=1e-12)
        np.testing.assert_allclose(robot.difference(q, q), np.zeros(robot.nv), atol=0)


def test_continuous_joints_live_on_the_circle() -> None:
    """Kinova: integrate keeps (cos θ, sin θ) on the unit circle and difference wraps angles."""
    kinova = ROBOTS["kinova"]()
    assert kinova.nq == 9 and kinova.nv == 6 and kinova.nq != kinova.nv
    continuous = [j for j in kinova.joints if j.kind == "continuous"]
    assert len(continuous) == 3
    rng = np.random.default_rng(13)
    q = kinova.random_configuration(rng)
    v = rng.uniform(-3.0, 3.0, kinova.nv)
    q1 = kinova.integrate(q, v, 1.0)
    for j in continuous:
        c, s = q1[j.idx_q : j.idx_q + 2]
        assert abs(c * c + s * s - 1.0) < 1e-12
        # the angle advanced by v_j (mod 2π)
        c0, s0 = q[j.idx_q : j.idx_q + 2]
        advanced = np.arctan2(s, c) - np.arctan2(s0, c0)
        assert abs(np.angle(np.exp(1j * (advanced - v[j.idx_v])))) < 1e-12
    # a full turn on a continuous joint is the same configuration
    turn = np.zeros(kinova.nv)
    turn[continuous[0].idx_v] = 2 * np.pi
    np.testing.assert_allclose(kinova.integrate(q, turn), q, atol=1e-12)
    np.testing.assert_allclose(kinova.difference(q, kinova.integrate(q, turn)), np.zeros(kinova.nv), atol=1e-12)


def test_coordinates_round_trip(robot: Robot) -> None:
    rng = np.random.default_rng(14)
    for _ in range(N_CONFIGS):
        theta = rng.uniform(-np.pi, np.pi, robot.nv) * (1 - 1e-9)
        q = robot.to_configuration(theta)
        assert q.shape == (robot.nq,)
        np.testing.assert_allclose(robot.to_coordinates(q), theta, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(robot.to_configuration(np.zeros(robot.nv)), robot.neutral())
    np.testing.assert_array_equal(robot.to_coordinates(robot.neutral()), np.zeros(robot.nv))
    if not robot.has_continuous_joints:  # identity maps
        theta = rng.uniform(-np.pi, np.pi, robot.nv)
        np.testing.assert_array_equal(robot.to_configuration(theta), theta)


def test_random_configuration_within_limits_and_reproducible(robot: Robot) -> None:
    lo, hi = robot.position_limits
    assert lo.shape == hi.shape == (robot.nv,)
    continuous = np.array([j.kind == "continuous" for j in robot.joints])
    assert np.all(np.isinf(lo[continuous])) and np.all(np.isinf(hi[continuous]))
    assert np.all(np.isfinite(lo[~continuous])) and np.all(lo[~continuous] < hi[~continuous])
    rng = np.random.default_rng(15)
    thetas = []
    for _ in range(200):
        q = robot.random_configuration(rng)
        assert q.shape == (robot.nq,)
        theta = robot.to_coordinates(q)
        assert np.all(theta[~continuous] >= lo[~continuous])
        assert np.all(theta[~continuous] <= hi[~continuous])
        assert np.all(np.abs(theta[continuous]) <= np.pi + 1e-12)
        thetas.append(theta)
    # the draws spread over the range (not all at one point)
    spread = np.ptp(np.array(thetas), axis=0)
    width = np.where(continuous, 2 * np.pi, hi - lo)
    assert np.all(spread > 0.8 * width)

    a = [robot.random_configuration(np.random.default_rng(123)) for _ in range(3)]
    np.testing.assert_array_equal(a[0], a[1])
    np.testing.assert_array_equal(a[0], a[2])
    b = robot.random_configuration(np.random.default_rng(124))
    assert not np.array_equal(a[0], b)


# ---------------------------------------------------------------------- fresh arrays
def test_returned_arrays_are_fresh(robot: Robot) -> None:
    rng = np.random.default_rng(16)
    q = robot.random_configuration(rng)
    v, a = rng.normal(size=robot.nv), rng.normal(size=robot.nv)
    q_in, v_in, a_in = q.copy(), v.copy(), a.copy()
    calls: dict[str, Callable[[], np.ndarray]] = {
        "mass_matrix": lambda: robot.mass_matrix(q),
        "coriolis_matrix": lambda: robot.coriolis_matrix(q, v),
        "gravity": lambda: robot.gravity(q),
        "forward_dynamics": lambda: robot.forward_dynamics(q, v, a),
        "inverse_dynamics": lambda: robot.inverse_dynamics(q, v, a),
        "integrate": lambda: robot.integrate(q, v, 0.1),
        "difference": lambda: robot.difference(q, robot.neutral()),
        "neutral": robot.neutral,
        "to_configuration": lambda: robot.to_configuration(np.zeros(robot.nv)),
        "to_coordinates": lambda: robot.to_coordinates(q),
        "reference_configuration": robot.reference_configuration,
    }
    for name, call in calls.items():
        first = call()
        expected = first.copy()
        second = call()
        assert first is not second, name
        assert not np.shares_memory(first, second), name
        first += 1.0  # mutate what the caller got
        np.testing.assert_array_equal(call(), expected, err_msg=name)
        np.testing.assert_array_equal(second, expected, err_msg=name)
    # and between *different* methods sharing Pinocchio's workspace
    M = robot.mass_matrix(q)
    M_copy = M.copy()
    robot.coriolis_matrix(q, v)
    robot.forward_dynamics(q, v, a)
    robot.mass_matrix(robot.neutral())
    np.testing.assert_array_equal(M, M_copy)
    # inputs are not modified
    np.testing.assert_array_equal(q, q_in)
    np.testing.assert_array_equal(v, v_in)
    np.testing.assert_array_equal(a, a_in)
    for prop in ("position_limits", "velocity_limits", "effort_limits"):
        got = getattr(robot, prop)
        arrays = got if isinstance(got, tuple) else (got,)
        saved = [x.copy() for x in arrays]
        for x in arrays:
            x[:] = -7.0
        again = getattr(robot, prop)
        for x, y in zip(again if isinstance(again, tuple) else (again,), saved, strict=True):
            np.testing.assert_array_equal(x, y, err_msg=prop)
