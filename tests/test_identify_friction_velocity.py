"""The Coulomb law's v_s chosen per joint (:mod:`armtrack.identify.friction_search`): on an arm
whose two joints' dry friction rises over different bands, the search finds each joint's own
v_s and the fit the exact friction; the shared normal equations score like a plain least-squares
solve; FrictionModel evaluates one v_s per joint and refuses a wrong count."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from armtrack.errors import ConfigError
from armtrack.identify import IdentifySettings, ModelTerms, MotionLog, identify
from armtrack.identify.friction_search import _NormalEquations
from armtrack.identify.regressor import FRICTION_VELOCITIES
from armtrack.models.friction import FrictionModel
from armtrack.trajectories import FourierSeries
from motions import random_fourier_at_rest

#: each joint's own v_s (rad/s), two of the candidates a factor 10 apart
V_S = (FRICTION_VELOCITIES[20], FRICTION_VELOCITIES[12])
DAMPING, COULOMB, ARMATURE = np.array([0.3, 0.2]), np.array([1.0, 0.5]), np.array([0.02, 0.01])


def _motion() -> FourierSeries:
    return random_fourier_at_rest(7, [0.2, -0.3], 0.2, 2)


@pytest.fixture(scope="module")
def log(paper) -> MotionLog:
    """Exact q̇, q̈; τ from Pinocchio's RNEA of the URDF plus the friction law written out here."""
    traj = _motion()
    t = np.arange(0.0, traj.duration, 0.002)
    q, v, a = traj.evaluate_many(t)
    model = pin.buildModelFromUrdf(str(paper.urdf_path))
    data = model.createData()
    rnea = np.stack([pin.rnea(model, data, *s) for s in zip(q, v, a, strict=True)])
    tau = rnea + ARMATURE * a + DAMPING * v + COULOMB * np.tanh(v / np.array(V_S))
    return MotionLog(t, q, tau, paper.joint_names, source="two bands", v=v, a=a)


def test_each_joint_gets_its_own_velocity_scale(paper, log):
    settings = IdentifySettings(method="ols", derivatives="given", min_velocity=0.0)
    result = identify([log], paper, settings)
    assert tuple(result.regressor.v_s) == V_S
    terms = result.joint_terms()
    assert np.allclose(terms["friction"], COULOMB, rtol=1e-8)
    assert np.allclose(terms["damping"], DAMPING, rtol=1e-8)
    assert np.allclose(terms["armature"][1], ARMATURE[1], rtol=1e-8)
    assert result.friction_model().velocity_scale == V_S
    assert result.friction_velocity_search["score"] < 1e-16


def test_one_common_velocity_scale_leaves_a_residual(paper, log):
    common = IdentifySettings(method="ols", derivatives="given", min_velocity=0.0,
                              terms=ModelTerms(friction_velocity=V_S[0]))  # fmt: skip
    result = identify([log], paper, common)
    assert result.residual_rms()[1] > 1e-3  # joint 2's band is 10 times narrower than the law's
    exact = IdentifySettings(
        method="ols", derivatives="given", min_velocity=0.0, terms=ModelTerms(friction_velocity=V_S)
    )
    assert np.all(identify([log], paper, exact).residual_rms() < 1e-9)


def test_the_shared_normal_equations_score_like_a_plain_solve():
    rng = np.random.default_rng(5)
    nv, n, r = 3, 200, 6
    Yb = rng.standard_normal((n * nv, r)) * np.array([1.0, 10.0, 0.1, 1.0, 3.0, 1.0])
    tau = rng.standard_normal(n * nv)
    Yb[np.arange(n * nv) % nv != 1, 4] = 0.0  # column 4 lives on joint 1's rows, as a friction column
    keep = rng.random(n * nv) > 0.2
    eq = _NormalEquations(Yb.copy(), tau, keep, nv)
    new = rng.standard_normal(n)
    eq.replace(4, 1, new)
    Y = Yb.copy()
    Y[1::nv, 4] = new
    beta = np.linalg.lstsq(Y[keep], tau[keep], rcond=None)[0]
    r_all = (tau - Y @ beta).reshape(-1, nv)
    expected = np.sum(np.mean(r_all**2, axis=0) / np.mean(tau.reshape(-1, nv) ** 2, axis=0))
    assert eq.score() == pytest.approx(expected, rel=1e-10)


def test_friction_model_with_one_scale_per_joint():
    f = FrictionModel((0.1, 0.2), (1.0, 0.5), (0.01, 0.1))
    v = np.array([[0.02, 0.02], [-0.3, 0.05]])
    expected = np.array([0.1, 0.2]) * v + np.array([1.0, 0.5]) * np.tanh(v / np.array([0.01, 0.1]))
    assert np.allclose(f.torque(v), expected, rtol=1e-15)
    assert f.to_dict()["velocity_scale"] == [0.01, 0.1]
    with pytest.raises(ConfigError, match=r"one per joint \(2\), got \(0.01, 0.1, 0.2\)"):
        FrictionModel((0.1, 0.2), (1.0, 0.5), (0.01, 0.1, 0.2))
    with pytest.raises(ConfigError, match="velocity_scale must be a positive speed"):
        FrictionModel((0.1, 0.2), (1.0, 0.5), (0.01, -0.1))
    with pytest.raises(ConfigError, match="friction_velocity has 3 values for 2 joints"):
        ModelTerms(friction_velocity=(0.01, 0.02, 0.03)).velocity_scales(2)
