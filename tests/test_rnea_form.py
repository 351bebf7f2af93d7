"""The RNEA form of the backstepping torque (eq. 14) against the matrix form and the closed form,
and the Property-3 check that guards it.

Expected torques are written out here from eq. 14 with M, C, G taken from
:mod:`armtrack.models.closed_form` (paper arm) or from Robot's CRBA / Coriolis matrix / gravity
(example-robot-data arms) — never from the controller under test.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pinocchio as pin
import pytest

from armtrack import BacksteppingController, Reference, Robot
from armtrack.errors import ConditionError, ConfigError
from armtrack.models import closed_form as cf
from armtrack.parts.controllers.backstepping import check_property3, property3_defect

RTOL = 1e-12
ROBOTS: dict[str, Callable[[], Robot]] = {
    "paper": Robot.paper_arm,
    "panda": lambda: Robot.from_example("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"]),
    "ur5": lambda: Robot.from_example("ur5"),
    "kinova": lambda: Robot.from_example("kinova"),  # continuous joints, nq = 9 > nv = 6
    "z1": lambda: Robot.from_example("z1", locked_joints=["jointGripper"]),
    "xarm7": lambda: Robot.from_example("xarm7"),
}
_CACHE: dict[str, Robot] = {}


@pytest.fixture(params=list(ROBOTS))
def robot(request: pytest.FixtureRequest) -> Robot:
    if request.param not in _CACHE:
        _CACHE[request.param] = ROBOTS[request.param]()
    return _CACHE[request.param]


def _spd(rng: np.random.Generator, n: int, lo: float, hi: float) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return Q @ np.diag(rng.uniform(lo, hi, n)) @ Q.T


def _cases(robot: Robot, seed: int, n: int = 25):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = robot.random_configuration(rng)
        v_hat = rng.uniform(-3.0, 3.0, robot.nv)
        q_d = robot.integrate(q, rng.normal(scale=0.3, size=robot.nv))
        yield q, v_hat, Reference(q_d, rng.uniform(-2.0, 2.0, robot.nv), rng.uniform(-5.0, 5.0, robot.nv))


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


# ---------------------------------------------------------------------- the identity behind the form
def test_polarisation_identity_of_the_coriolis_term(robot: Robot) -> None:
    """C(q, a) b = ¼ [h(a + b) − h(a − b)] with h(w) = rnea(q, w, 0) − G(q) = C(q, w) w."""
    rng = np.random.default_rng(0)
    data = robot.model.createData()
    zero = np.zeros(robot.nv)
    for _ in range(10):
        q = robot.random_configuration(rng)
        a, b = rng.normal(size=(2, robot.nv))

        def h(w: np.ndarray, q: np.ndarray = q) -> np.ndarray:
            return pin.rnea(robot.model, data, q, w, zero) - robot.gravity(q)

        expected = robot.coriolis_matrix(q, a) @ b
        assert _rel(0.25 * (h(a + b) - h(a - b)), expected) < 1e-12


# ---------------------------------------------------------------------- agreement with the matrix form
def test_rnea_form_matches_the_closed_form_on_the_paper_arm(paper: Robot) -> None:
    rng = np.random.default_rng(1)
    L1, K1 = _spd(rng, 2, 1.5, 4.0), _spd(rng, 2, 10.0, 50.0)
    ctrl = BacksteppingController(paper, L1, K1, form="rnea")
    for q, v_hat, ref in _cases(paper, 2):
        z1 = q - ref.q
        v_r = ref.v - L1 @ z1
        model_part = cf.mass_matrix(q) @ ref.a + cf.coriolis_matrix(q, v_hat) @ v_r + cf.gravity(q)
        assert _rel(ctrl.model_torque(q, v_hat, v_r, ref.a), model_part) < RTOL
        tau = model_part - z1 - K1 @ (v_hat - v_r)
        assert _rel(ctrl.torque(0.0, q, v_hat, ref), tau) < RTOL


def test_rnea_form_matches_the_matrix_form(robot: Robot) -> None:
    """Model part M q̈_d + C(q, q̂̇) q̇_r + G and the whole torque agree to 1e-12 (relative)."""
    rng = np.random.default_rng(3)
    n = robot.nv
    L1, K1 = _spd(rng, n, 1.5, 4.0), _spd(rng, n, 10.0, 50.0)
    rnea_form = BacksteppingController(robot, L1, K1, form="rnea")
    matrix_form = BacksteppingController(robot, L1, K1, form="matrix")
    auto_form = BacksteppingController(robot, L1, K1)
    assert auto_form.form == "auto"  # the default: the matrix form in Python, the RNEA form compiled
    for q, v_hat, ref in _cases(robot, 4):
        z1 = robot.difference(ref.q, q)
        v_r = ref.v - L1 @ z1
        model_part = robot.mass_matrix(q) @ ref.a + robot.coriolis_matrix(q, v_hat) @ v_r + robot.gravity(q)
        assert _rel(rnea_form.model_torque(q, v_hat, v_r, ref.a), model_part) < RTOL
        tau = model_part - z1 - K1 @ (v_hat - v_r)
        assert _rel(rnea_form.torque(0.0, q, v_hat, ref), tau) < RTOL
        assert _rel(matrix_form.torque(0.0, q, v_hat, ref), tau) < RTOL
        assert _rel(auto_form.torque(0.0, q, v_hat, ref), tau) < RTOL


def test_describe_names_the_form(paper: Robot) -> None:
    assert BacksteppingController(paper).describe()["form"] == "auto"
    assert BacksteppingController(paper, form="matrix").describe()["form"] == "matrix"
    assert BacksteppingController(paper, form="rnea").describe()["form"] == "rnea"


def test_unknown_form_is_refused(paper: Robot) -> None:
    with pytest.raises(ConfigError, match=r"form must be one of \('auto', 'matrix', 'rnea'\), got 'christoffel'"):
        BacksteppingController(paper, form="christoffel")


# ---------------------------------------------------------------------- Property 3 and its check
def _h(q: np.ndarray) -> float:
    p = cf.PAPER_PARAMS
    return p.m2 * p.l1 * p.lc2 * np.sin(q[1])


def other_factorisation(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """A valid but non-Christoffel C of the paper arm: C'(q, q̇) q̇ = C(q, q̇) q̇ for every q̇,
    yet C'(q, x) y ≠ C'(q, y) x (Property 3 fails)."""
    h = _h(q)
    return np.array([[-2.0 * h * v[1], -h * v[1]], [h * v[0], 0.0]])


def test_the_other_factorisation_is_a_valid_coriolis_matrix_that_breaks_property3() -> None:
    rng = np.random.default_rng(5)
    q = rng.uniform(0.3, 1.2, 2)  # sin q2 ≠ 0
    x, y = rng.normal(size=(2, 2))
    np.testing.assert_allclose(other_factorisation(q, x) @ x, cf.coriolis_matrix(q, x) @ x, rtol=1e-14)
    assert np.linalg.norm(other_factorisation(q, x) @ y - other_factorisation(q, y) @ x) > 1e-3


def test_pinocchio_coriolis_satisfies_property3_on_every_model(robot: Robot) -> None:
    """Pinocchio's C is built from Christoffel symbols: C(q, x) y = C(q, y) x (checked here
    directly) and the check agrees, so the refusal below can only be shown with a
    user-supplied, non-Christoffel C."""
    rng = np.random.default_rng(9)
    for _ in range(10):
        q = robot.random_configuration(rng)
        x, y = rng.normal(size=(2, robot.nv))
        Cxy, Cyx = robot.coriolis_matrix(q, x) @ y, robot.coriolis_matrix(q, y) @ x
        assert np.linalg.norm(Cxy - Cyx) <= 1e-12 * max(1.0, np.linalg.norm(Cxy))
    asym, mismatch = property3_defect(robot)
    assert asym < 1e-12 and mismatch < 1e-12
    check_property3(robot)  # does not raise


def test_rnea_form_is_refused_for_a_non_christoffel_coriolis(paper: Robot) -> None:
    asym, _ = property3_defect(paper, other_factorisation)
    assert asym > 0.1
    with pytest.raises(ConditionError, match=r"needs Property 3, C\(q, x\) y = C\(q, y\) x.*form='matrix'"):
        BacksteppingController(paper, form="rnea", coriolis=other_factorisation)
    with pytest.raises(ConditionError, match="violates it"):
        check_property3(paper, other_factorisation)


def test_matrix_form_uses_a_supplied_coriolis_as_given(paper: Robot) -> None:
    """With q̂̇ = q̇_r both factorisations give the same torque; otherwise they differ."""
    ctrl = BacksteppingController(paper, coriolis=other_factorisation)
    christoffel = BacksteppingController(paper)
    rng = np.random.default_rng(6)
    q = np.array([0.4, 0.9])
    ref = Reference(q.copy(), rng.normal(size=2), rng.normal(size=2))  # z1 = 0, so q̇_r = q̇_d
    np.testing.assert_allclose(ctrl.torque(0.0, q, ref.v, ref), christoffel.torque(0.0, q, ref.v, ref), rtol=1e-13)
    v_hat = ref.v + 1.0
    z1 = np.zeros(2)
    v_r = ref.v
    expected = (
        cf.mass_matrix(q) @ ref.a + other_factorisation(q, v_hat) @ v_r + cf.gravity(q) - z1 - 30.0 * (v_hat - v_r)
    )
    np.testing.assert_allclose(ctrl.torque(0.0, q, v_hat, ref), expected, rtol=1e-12)
    assert np.abs(ctrl.torque(0.0, q, v_hat, ref) - christoffel.torque(0.0, q, v_hat, ref)).max() > 1e-3


def test_rnea_form_is_refused_for_a_symmetric_coriolis_of_another_model(paper: Robot) -> None:
    """Twice the Christoffel C satisfies Property 3 but is not this robot's Coriolis term."""

    def doubled(q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return 2.0 * cf.coriolis_matrix(q, v)

    with pytest.raises(ConditionError, match=r"C\(q, q̇\) q̇ ≠ rnea\(q, q̇, 0\) − G\(q\).*another model"):
        BacksteppingController(paper, form="rnea", coriolis=doubled)


def test_closed_form_coriolis_is_accepted_by_the_rnea_form(paper: Robot) -> None:
    ctrl = BacksteppingController(paper, form="rnea", coriolis=cf.coriolis_matrix)
    assert ctrl.form == "rnea"


def test_coriolis_must_be_callable_and_square(paper: Robot) -> None:
    with pytest.raises(ConfigError, match="coriolis must be a callable"):
        BacksteppingController(paper, coriolis=np.eye(2))  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"must return an \(2, 2\) matrix, got shape \(3, 3\)"):
        BacksteppingController(paper, form="rnea", coriolis=lambda q, v: np.eye(3))
