"""Robot constants m_m, m_M (eq. 3) and c_M (eq. 6) against closed forms and brute-force grids.

The truths are computed here: the paper arm's M depends on q2 only, so a fine 1-D grid of its
closed-form eigenvalues gives m_m and m_M; its C(q, x) = h(q2) [[−x2, −(x1 + x2)], [x1, 0]] with
h = m2 l1 lc2 sin q2 (Section 5), so a grid over q2 and the direction of x gives c_M.
"""

from __future__ import annotations

import numpy as np
import pytest

from armtrack.analysis import robot_constants
from armtrack.analysis.constants import tensor_norm
from armtrack.errors import ConfigError, ShapeError
from armtrack.models import closed_form as cf
from armtrack.robot import Robot

# Table 1 of the paper, written out
M2, L1, LC2 = 5.0, 0.5, 0.25


@pytest.fixture(scope="module")
def paper_constants(paper: Robot):
    return robot_constants(paper)


def _eig_2x2(a: np.ndarray, b: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues of [[a, b], [b, d]], elementwise: (tr ∓ √(tr² − 4 det)) / 2."""
    tr, det = a + d, a * d - b * b
    root = np.sqrt(tr * tr - 4.0 * det)
    return 0.5 * (tr - root), 0.5 * (tr + root)


def _closed_form_eigs(q2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    Ms = np.array([cf.mass_matrix(np.array([0.0, a])) for a in q2])
    return _eig_2x2(Ms[:, 0, 0], Ms[:, 0, 1], Ms[:, 1, 1])


def test_mass_bounds_of_paper_arm_match_closed_form_grid(paper_constants) -> None:
    q2 = np.linspace(-np.pi, np.pi, 40001)  # spacing 1.6e-4 rad; the extremes are flat (zero slope)
    lo, hi = _closed_form_eigs(q2)
    assert paper_constants.m_m == pytest.approx(lo.min(), rel=1e-6)
    assert paper_constants.m_M == pytest.approx(hi.max(), rel=1e-6)
    # a search can only miss on the unsafe side; within round-off it must not pass the truth
    assert paper_constants.m_m >= lo.min() * (1 - 1e-9)
    assert paper_constants.m_M <= hi.max() * (1 + 1e-9)


def test_mass_bounds_over_a_user_box(paper: Robot) -> None:
    box = ([-1.0, np.pi / 2], [1.0, np.pi])
    k = robot_constants(paper, box, samples=400)
    q2 = np.linspace(np.pi / 2, np.pi, 20001)
    lo, hi = _closed_form_eigs(q2)
    assert k.m_m == pytest.approx(lo.min(), rel=1e-6)
    assert k.m_M == pytest.approx(hi.max(), rel=1e-6)
    assert k.region.source == "user box"
    assert np.pi / 2 - 1e-12 <= k.where["m_M"].theta[1] <= np.pi + 1e-12


def test_coriolis_bound_of_paper_arm_matches_brute_force(paper: Robot, paper_constants) -> None:
    # σ_max of h·A(x), A(x) = [[−x2, −(x1 + x2)], [x1, 0]], for x = (cos φ, sin φ)
    q2 = np.linspace(-np.pi, np.pi, 721)
    phi = np.linspace(0.0, np.pi, 20001)  # x and −x give the same σ
    x1, x2 = np.cos(phi), np.sin(phi)
    a, b, c, d = -x2, -(x1 + x2), x1, 0.0 * x1
    # singular values of [[a, b], [c, d]]: √ of the eigenvalues of its Gram matrix
    g11, g12, g22 = a * a + c * c, a * b + c * d, b * b + d * d
    _, top = _eig_2x2(g11, g12, g22)
    s_unit = np.sqrt(top).max()  # max over φ of σ_max(A(x))
    h = M2 * L1 * LC2 * np.abs(np.sin(q2))
    brute = float((h * s_unit).max())
    assert paper_constants.c_M == pytest.approx(brute, rel=1e-6)
    # the reported point attains it: Pinocchio's C at (θ, x), ‖x‖ = 1
    where = paper_constants.where["c_M"]
    assert np.linalg.norm(where.x) == pytest.approx(1.0, abs=1e-9)
    sigma = np.linalg.norm(paper.coriolis_matrix(where.q, where.x), 2)
    assert sigma == pytest.approx(paper_constants.c_M, rel=1e-9)
    assert abs(np.sin(where.theta[1])) == pytest.approx(1.0, abs=1e-4)


def test_bounds_hold_at_random_states(paper: Robot, paper_constants) -> None:
    rng = np.random.default_rng(11)
    for _ in range(300):
        q = paper.random_configuration(rng)
        x = rng.normal(size=2)
        eig = np.linalg.eigvalsh(paper.mass_matrix(q))
        assert paper_constants.m_m <= eig[0] * (1 + 1e-9)
        assert eig[-1] <= paper_constants.m_M * (1 + 1e-9)
        assert np.linalg.norm(paper.coriolis_matrix(q, x), 2) <= paper_constants.c_M * np.linalg.norm(x) * (1 + 1e-9)


def test_first_joint_is_dropped_and_stated(paper: Robot, paper_constants) -> None:
    assert paper_constants.dropped == {"M": ("joint1",), "C": ("joint1",)}
    # independently: M does not depend on q1, does depend on q2
    M0 = cf.mass_matrix(np.array([0.0, 0.4]))
    np.testing.assert_allclose(cf.mass_matrix(np.array([2.1, 0.4])), M0, rtol=0, atol=0)
    assert np.abs(cf.mass_matrix(np.array([0.0, 1.4])) - M0).max() > 0.1
    text = " ".join(paper_constants.search)
    assert "1-D search over ['joint2']" in text
    assert "dropped ['joint1']" in text
    assert "seed 0" in text and "L-BFGS-B" in text and "evaluations" in text


def test_panda_drops_only_its_first_joint() -> None:
    panda = Robot.from_example("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    k = robot_constants(panda, samples=300, starts=2)
    assert k.dropped["M"] == ("panda_joint1",)
    assert k.dropped["C"] == ("panda_joint1",)
    # self-consistency: the eigenvalues at the configurations reported are the constants
    assert np.linalg.eigvalsh(panda.mass_matrix(k.where["m_m"].q))[0] == pytest.approx(k.m_m, rel=1e-12)
    assert np.linalg.eigvalsh(panda.mass_matrix(k.where["m_M"].q))[-1] == pytest.approx(k.m_M, rel=1e-12)
    lo, hi = k.region.lower, k.region.upper
    for name in ("m_m", "m_M", "c_M"):
        theta = k.where[name].theta
        assert np.all(theta >= lo - 1e-12) and np.all(theta <= hi + 1e-12)


def test_continuous_joints_search_the_full_circle() -> None:
    robot = Robot.from_example("double_pendulum_continuous")
    k = robot_constants(robot, samples=200, starts=1)
    np.testing.assert_allclose(k.region.lower, [-np.pi, -np.pi])
    np.testing.assert_allclose(k.region.upper, [np.pi, np.pi])
    assert len(k.region.notes) == 2 and "continuous joint" in k.region.notes[0]
    assert k.where["m_m"].q.shape == (robot.nq,)


def test_tensor_norm_against_sphere_grid() -> None:
    rng = np.random.default_rng(5)
    T = rng.normal(size=(3, 3, 3))
    value, x = tensor_norm(T)
    # brute force over a grid of the unit sphere (x and −x are equivalent: upper half)
    th = np.linspace(0.0, np.pi / 2, 401)
    ph = np.linspace(0.0, 2 * np.pi, 1601)
    TH, PH = np.meshgrid(th, ph, indexing="ij")
    X = np.stack([np.sin(TH) * np.cos(PH), np.sin(TH) * np.sin(PH), np.cos(TH)], axis=-1).reshape(-1, 3)
    mats = np.einsum("ki,iab->kab", X, T)
    brute = np.linalg.norm(mats, ord=2, axis=(1, 2)).max()
    assert value == pytest.approx(brute, rel=1e-4)
    assert value >= brute * (1 - 1e-9)  # the grid cannot beat the true maximum
    assert np.linalg.norm(np.tensordot(x, T, axes=1), 2) == pytest.approx(value, rel=1e-12)


def test_bad_regions_are_refused(paper: Robot) -> None:
    with pytest.raises(ConfigError, match=r"lower > upper for joints \['joint2'\].*box is empty"):
        robot_constants(paper, ([0.0, 1.0], [1.0, 0.5]), samples=10)
    with pytest.raises(ShapeError, match="region lower must have shape \\(2,\\)"):
        robot_constants(paper, ([0.0], [1.0, 0.5]), samples=10)
    with pytest.raises(ConfigError, match="region must be \\(lower, upper\\)"):
        robot_constants(paper, 3.0, samples=10)
    with pytest.raises(ConfigError, match="samples must be a positive integer"):
        robot_constants(paper, samples=0)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"seed": -1}, "seed must be an integer ≥ 0, got -1"),
        ({"seed": 1.5}, "seed must be an integer ≥ 0, got 1.5"),
        ({"starts": -1}, "starts must be an integer ≥ 0, got -1"),
        ({"samples": "many"}, "samples must be a positive integer, got str 'many'"),
    ],
)
def test_bad_search_settings_are_refused(paper: Robot, kwargs: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        robot_constants(paper, **{"samples": 10, **kwargs})


def test_without_local_optimisation_the_search_says_so(paper: Robot) -> None:
    k = robot_constants(paper, samples=50, starts=0)
    assert all("(no local optimisation)" in line and "L-BFGS-B" not in line for line in k.search)
