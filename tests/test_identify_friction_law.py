"""The friction law's lead T and shape σ (tanh or a ramp), chosen per joint by
:func:`~armtrack.identify.friction_search.choose_friction_law` and fed forward on the reference:
FrictionModel evaluates τ_f = b q̇ + f_c σ((q̇ + T q̈) / v_s) as written out here; on an arm whose
joints' dry friction leads the velocity and rises as a ramp, the search finds each joint's law
and the fit the exact friction; the feed-forward evaluates the law on q̈_d and leaves the compiled
path; an identification folder's law is read back."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from armtrack.errors import ConfigError
from armtrack.identify import IdentifySettings, ModelTerms, MotionLog, identify
from armtrack.identify.regressor import FRICTION_LEADS, FRICTION_VELOCITIES
from armtrack.models.friction import FrictionModel
from armtrack.parts.controllers import BacksteppingController
from armtrack.parts.controllers.feedforward import FrictionCompensated
from armtrack.reference import Reference
from motions import random_fourier_at_rest

#: joint 1: tanh, no lead; joint 2: a ramp that leads the velocity by 7.5 ms
V_S = (FRICTION_VELOCITIES[16], FRICTION_VELOCITIES[12])
LEAD = (0.0, FRICTION_LEADS[7])
DAMPING, COULOMB, ARMATURE = np.array([0.3, 0.2]), np.array([1.0, 0.5]), np.array([0.02, 0.01])


def _law(v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """f_c σ((q̇ + T q̈) / v_s) written out: tanh on joint 1, clip(·, −1, 1) on joint 2."""
    x = (v + np.array(LEAD) * a) / np.array(V_S)
    return COULOMB * np.column_stack([np.tanh(x[:, 0]), np.clip(x[:, 1], -1.0, 1.0)])


@pytest.fixture(scope="module")
def log(paper) -> MotionLog:
    """Exact q̇, q̈; τ from Pinocchio's RNEA of the URDF plus the law above."""
    traj = random_fourier_at_rest(7, [0.2, -0.3], 0.2, 2)
    t = np.arange(0.0, traj.duration, 0.002)
    q, v, a = traj.evaluate_many(t)
    model = pin.buildModelFromUrdf(str(paper.urdf_path))
    data = model.createData()
    rnea = np.stack([pin.rnea(model, data, *s) for s in zip(q, v, a, strict=True)])
    tau = rnea + ARMATURE * a + DAMPING * v + _law(v, a)
    return MotionLog(t, q, tau, paper.joint_names, source="lead and ramp", v=v, a=a)


def test_friction_model_with_a_lead_and_a_ramp():
    f = FrictionModel((0.1, 0.2), (1.0, 0.5), (0.01, 0.1), lead=(0.0, 0.005), shape=("tanh", "ramp"))
    v, a = np.array([[0.004, 0.02], [-0.3, -0.06]]), np.array([[1.0, 4.0], [0.0, -10.0]])
    x = (v + np.array([0.0, 0.005]) * a) / np.array([0.01, 0.1])
    expected = np.array([0.1, 0.2]) * v + np.array([1.0, 0.5]) * np.column_stack(
        [np.tanh(x[:, 0]), np.clip(x[:, 1], -1, 1)]
    )
    assert np.allclose(f.torque(v, a), expected, rtol=1e-15)
    assert not f.is_plain and FrictionModel((0.1, 0.2), (1.0, 0.5)).is_plain
    assert f.to_dict()["lead"] == [0.0, 0.005] and f.to_dict()["shape"] == ["tanh", "ramp"]
    with pytest.raises(ConfigError, match=r"needs q̈ as well as q̇"):
        f.torque(v)
    with pytest.raises(ConfigError, match="lead must be a finite time in s"):
        FrictionModel((0.1, 0.2), (1.0, 0.5), lead=(0.0, np.nan))
    with pytest.raises(ConfigError, match=r"shape must be one of tanh, ramp, or one per joint \(2\), got 'step'"):
        FrictionModel((0.1, 0.2), (1.0, 0.5), shape="step")
    with pytest.raises(ConfigError, match="friction_shape must be 'tanh' or 'ramp'"):
        ModelTerms(friction_shape=("tanh", "sign"))


def test_the_search_finds_each_joints_lead_and_shape(paper, log):
    result = identify([log], paper, IdentifySettings(method="ols", derivatives="given", min_velocity=0.0))
    law = result.friction_model()
    assert law.velocity_scale == V_S
    assert law.lead == pytest.approx(LEAD, abs=1e-15)
    assert law.shape == ("tanh", "ramp")
    terms = result.joint_terms()
    assert np.allclose(terms["friction"], COULOMB, rtol=1e-8)
    assert np.allclose(terms["damping"], DAMPING, rtol=1e-8)
    assert result.friction_velocity_search["score"] < 1e-16


def test_the_plain_law_leaves_a_residual_the_found_law_does_not(paper, log):
    plain = IdentifySettings(
        method="ols", derivatives="given", min_velocity=0.0, terms=ModelTerms(friction_velocity=V_S)
    )
    assert identify([log], paper, plain).residual_rms()[1] > 1e-3
    given = ModelTerms(friction_velocity=V_S, friction_lead=LEAD, friction_shape=("tanh", "ramp"))
    exact = IdentifySettings(method="ols", derivatives="given", min_velocity=0.0, terms=given)
    assert np.all(identify([log], paper, exact).residual_rms() < 1e-9)


def test_the_feedforward_evaluates_the_law_on_the_reference_acceleration(paper):
    law = FrictionModel(tuple(DAMPING), tuple(COULOMB), V_S, lead=LEAD, shape=("tanh", "ramp"))
    inner = BacksteppingController(paper)
    wrapped = FrictionCompensated(inner, law)
    ref = Reference(q=np.array([0.1, -0.2]), v=np.array([0.003, -0.001]), a=np.array([0.5, 0.4]))
    q, v_hat = np.array([0.11, -0.19]), np.array([0.0, 0.01])
    expected = inner.torque(0.0, q, v_hat, ref) + DAMPING * ref.v + _law(ref.v[None], ref.a[None])[0]
    assert np.allclose(wrapped.torque(0.0, q, v_hat, ref), expected, rtol=1e-14)
    assert np.allclose(wrapped.start(1e-3).torque(0.0, q, v_hat, ref), expected, rtol=1e-14)
    assert wrapped.native_form() is None  # the compiled τ_f is b q̇_d + f_c tanh(q̇_d / v_s) alone


def test_an_identification_folder_gives_its_law_back(paper, log, tmp_path):
    from armtrack.identify import report
    from armtrack.parts.identified import load_identified

    result = identify([log], paper, IdentifySettings(method="ols", derivatives="given", min_velocity=0.0))
    report.write(result, tmp_path / "id", figures=False)
    info = json.loads((tmp_path / "id" / "identification.json").read_text())
    assert info["friction_model"]["shape"] == ["tanh", "ramp"]
    friction = load_identified(tmp_path / "id").friction
    assert friction.velocity_scale == V_S and friction.shape == ("tanh", "ramp")
    assert friction.lead == pytest.approx(LEAD, abs=1e-15)
