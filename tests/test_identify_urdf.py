"""``identified.urdf`` and the identification folder as the loop's model (issue 20, §2–3):
the URDF is the input text with only the inertials and dynamics replaced, it loads in armtrack
and in plain Pinocchio, welded links stay as they were, and ``[model] identified`` gives the
controller M(q) + diag(I_a) and the identified friction fed forward on q̇_d."""

from __future__ import annotations

import json
import re

import numpy as np
import pinocchio as pin
import pytest

from armtrack import Robot
from armtrack.errors import ArmtrackFileNotFoundError, ConfigError
from armtrack.experiment import experiment_from_dict
from armtrack.identify import IdentifySettings, ModelTerms, MotionLog, identify
from armtrack.identify import report as id_report
from armtrack.models.friction import FrictionModel
from armtrack.parts.controllers import BacksteppingController, FrictionCompensated
from armtrack.parts.identified import load_identified
from armtrack.reference import Reference
from armtrack.simulation import native
from armtrack.trajectories import FourierSeries

# on one worker (`make test` distributes with --dist loadgroup, one test at a time otherwise):
# the identification folder is written once (its module fixture), not once per worker
pytestmark = pytest.mark.xdist_group("identify_urdf")

V_S = 0.01


def _series(n: int, seed: int, H: int = 3, f0: float = 0.2, scale: float = 0.25, start=None) -> FourierSeries:
    rng = np.random.default_rng(seed)
    k = np.arange(1, H + 1)
    a, b = scale * rng.standard_normal((n, H)) / k, scale * rng.standard_normal((n, H)) / k
    a[:, -1] = -(a[:, :-1] @ k[:-1]) / k[-1]
    b[:, -1] = -(b[:, :-1] @ k[:-1] ** 2) / k[-1] ** 2
    return FourierSeries(np.zeros(n) if start is None else start, a, b, f0, periods=2)


def _synthetic(robot: Robot, truth: pin.Model, damping, coulomb, seed=1, start=None) -> MotionLog:
    """A noise-free log with exact derivatives: τ = RNEA of ``truth`` (armature set) + friction."""
    traj = _series(robot.nv, seed, start=start)
    t = np.arange(0.0, traj.duration, 0.02)
    q, v, a = traj.evaluate_many(t)
    d = truth.createData()
    tau = np.stack([pin.rnea(truth, d, q[i], v[i], a[i]) for i in range(len(t))])
    tau += damping * v + coulomb * np.tanh(v / V_S)
    return MotionLog(t, q, tau, robot.joint_names, source="synthetic", v=v, a=a)


def _perturbed(robot: Robot, armature) -> pin.Model:
    """The robot's model with a small ball (10 % of the body's mass, 2 cm radius) added to every
    body 3 cm off its centre of mass — still rigid bodies, whatever the welded links — and rotor inertia."""
    model = robot.model.copy()
    for i in range(1, model.njoints):
        body = model.inertias[i]
        m = 0.1 * body.mass
        ball = pin.Inertia(m, body.lever + np.array([0.03, -0.02, 0.01]), 0.4 * m * 0.02**2 * np.eye(3))
        model.inertias[i] = body + ball
    model.armature = np.asarray(armature, dtype=float)
    return model


SETTINGS = IdentifySettings(terms=ModelTerms(friction_velocity=V_S), derivatives="given", min_velocity=0.0)


@pytest.fixture(scope="module")
def paper_folder(paper, tmp_path_factory):
    truth = _perturbed(paper, [0.05, 0.02])
    log = _synthetic(paper, truth, np.array([0.3, 0.2]), np.array([1.0, 0.5]))
    result = identify([log], paper, SETTINGS)
    out = tmp_path_factory.mktemp("identified")
    id_report.write(result, out, figures=False)
    return result, out


def _without(text: str) -> str:
    text = re.sub(r"[ \t]*<inertial>.*?</inertial>\n?", "", text, flags=re.S)
    return re.sub(r"[ \t]*<dynamics [^>]*/>\n?", "", text)


def test_only_the_inertials_and_dynamics_change(paper, paper_folder):
    _, out = paper_folder
    before = paper.urdf_path.read_text()
    after = (out / "identified.urdf").read_text()
    assert before != after
    assert _without(after) == _without(before)  # every other byte kept
    assert after.count("<dynamics ") == 2 and after.count("<inertial>") == 2


def test_identified_urdf_loads_in_armtrack_and_in_plain_pinocchio(paper_folder):
    result, out = paper_folder
    robot = Robot.from_urdf(out / "identified.urdf")  # with all of armtrack's checks
    plain = pin.buildModelFromUrdf(str(out / "identified.urdf"))
    for model in (robot.model, plain):
        got = np.concatenate([model.inertias[i].toDynamicParameters() for i in (1, 2)])
        assert np.allclose(got, result.pi[:20], rtol=1e-12, atol=1e-14)
        terms = result.joint_terms()
        assert np.allclose(model.damping, terms["damping"]) and np.allclose(model.friction, terms["friction"])


def test_identification_json_has_the_report(paper_folder):
    result, out = paper_folder
    info = json.loads((out / "identification.json").read_text())
    assert info["format"] == "armtrack-identification" and info["rank"] == result.base.rank == 11
    assert info["condition_number"] == pytest.approx(result.condition)
    assert {"damping", "friction", "armature", "offset"} <= set(info["joints"]["joint2"])
    assert info["joints"]["joint2"]["armature"] == pytest.approx(0.02, rel=1e-8)
    params = info["base_parameters"]
    assert len(params) == 11 and all({"combination", "value", "sigma", "nominal"} <= set(p) for p in params)
    assert info["provenance"]["robot_file_sha256"] and info["consistency"]["ok"]


def test_the_folder_as_the_model_adds_the_rotor_inertia(paper_folder):
    """M of the loaded model = CRBA of the identified URDF (plain Pinocchio) + diag(I_a)."""
    result, out = paper_folder
    ident = load_identified(out)
    plain = pin.buildModelFromUrdf(str(out / "identified.urdf"))
    d = plain.createData()
    I_a = result.joint_terms()["armature"]
    rng = np.random.default_rng(4)
    for _ in range(10):
        q = rng.uniform(-3, 3, 2)
        M = pin.crba(plain, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        assert np.allclose(ident.robot.mass_matrix(q), M + np.diag(I_a), rtol=1e-13, atol=1e-13)
        v, a = rng.standard_normal(2), rng.standard_normal(2)
        assert np.allclose(ident.robot.inverse_dynamics(q, v, a), pin.rnea(plain, d, q, v, a) + I_a * a, atol=1e-12)
    assert ident.friction.velocity_scale == V_S
    assert np.allclose(ident.friction.coulomb, result.joint_terms()["friction"])


def test_model_identified_feeds_the_friction_forward(paper, paper_folder):
    _, out = paper_folder
    exp = experiment_from_dict(
        {"robot": {"example": "paper_arm"}, "trajectory": {"family": "paper2"}, "model": {"identified": str(out)},
         "simulation": {"mode": "sampled", "t_final": 1.0}},
    )  # fmt: skip
    ctrl = exp.parts()["controller"]
    assert isinstance(ctrl, FrictionCompensated)
    plain = BacksteppingController(exp.controller_model, 2.0, 30.0)
    q, v_hat = np.array([0.2, -0.1]), np.array([0.3, 0.4])
    ref = Reference(np.array([0.1, 0.1]), np.array([0.5, -0.7]), np.array([0.2, 0.1]))
    f = exp.model_friction
    expected = (
        plain.torque(0.0, q, v_hat, ref) + np.array(f.damping) * ref.v + np.array(f.coulomb) * np.tanh(ref.v / V_S)
    )
    assert np.allclose(ctrl.torque(0.0, q, v_hat, ref), expected, atol=1e-12)
    res = exp.simulate()
    with native.disabled():
        python = exp.simulate()
    assert python.info["sample_period"]["implementation"] == "python"
    if native.module() is None:  # without the extension the Python path runs, and says why
        assert res.info["sample_period"]["implementation"] == "python"
        return
    # the compiled form (the law's plus the same τ_f on q̇_d) gives the Python run's numbers
    assert res.info["sample_period"]["implementation"] == "compiled"
    assert float(np.max(np.abs(res.q - python.q))) <= 1e-12


def test_welded_links_stay_as_the_urdf_says(panda, tmp_path):
    """Panda with its fingers locked: body 7 is link7 + link8 + hand + fingers. The identification
    writes π_7 − F_7 into link7 only; loaded with the same locks, body 7 is π_7 again."""
    truth = _perturbed(panda, np.full(7, 0.1))
    start = panda.to_coordinates(panda.reference_configuration())
    log = _synthetic(panda, truth, np.full(7, 0.2), np.full(7, 0.3), seed=5, start=start)
    result = identify([log], panda, SETTINGS)
    id_report.write(result, tmp_path, figures=False)
    text = (tmp_path / "identified.urdf").read_text()
    original = panda.urdf_path.read_text()
    for link in ("panda_link8", "panda_hand", "panda_leftfinger"):  # the welded links' inertials are kept
        pattern = rf'<link name="{link}">.*?</link>'
        assert re.search(pattern, text, re.S).group(0) == re.search(pattern, original, re.S).group(0)
    ident = load_identified(tmp_path)
    got = np.concatenate([ident.robot.model.inertias[i].toDynamicParameters() for i in range(1, 8)])
    assert np.allclose(got, result.pi[:70], rtol=1e-10, atol=1e-12)
    rng = np.random.default_rng(2)
    d = truth.createData()
    for _ in range(5):  # and the torque is the true arm's
        q = panda.random_configuration(rng)
        v, a = rng.standard_normal(7), rng.standard_normal(7)
        tau = ident.robot.inverse_dynamics(q, v, a) + ident.friction.torque(v)
        expected = pin.rnea(truth, d, q, v, a) + 0.2 * v + 0.3 * np.tanh(v / V_S)
        assert np.allclose(tau, expected, atol=1e-7 * np.abs(expected).max())


def test_bad_identification_folders(tmp_path, paper_folder):
    with pytest.raises(ArmtrackFileNotFoundError, match="identification folder not found"):
        load_identified(tmp_path / "none")
    with pytest.raises(ArmtrackFileNotFoundError, match=r"has no identification\.json"):
        load_identified(tmp_path)
    _, out = paper_folder
    (tmp_path / "identified.urdf").write_text((out / "identified.urdf").read_text())
    (tmp_path / "identification.json").write_text('{"format": "other"}')
    with pytest.raises(ConfigError, match="not an armtrack identification"):
        load_identified(tmp_path)


def test_friction_model_law_and_checks():
    f = FrictionModel((0.1, 0.2), (1.0, 0.0), 0.02)
    v = np.array([[0.5, -1.0], [0.0, 0.01]])
    assert np.allclose(f.torque(v), np.array([0.1, 0.2]) * v + np.array([1.0, 0.0]) * np.tanh(v / 0.02))
    with pytest.raises(ConfigError, match="must be finite and ≥ 0"):
        FrictionModel((-0.1, 0.0), (0.0, 0.0))
    with pytest.raises(ConfigError, match="damping has 1 values and coulomb 2"):
        FrictionModel((0.1,), (0.0, 0.0))
    with pytest.raises(ConfigError, match="velocity_scale must be a positive speed"):
        FrictionModel((0.0,), (0.0,), 0.0)


def test_friction_law_is_the_plants(paper):
    """One law: the default v_s and the torque of PinocchioPlant's friction."""
    from armtrack.models.friction import DEFAULT_VELOCITY_SCALE
    from armtrack.parts.plants import PinocchioPlant
    from armtrack.parts.plants.pinocchio import DEFAULT_FRICTION_VELOCITY

    assert DEFAULT_VELOCITY_SCALE == DEFAULT_FRICTION_VELOCITY
    plant = PinocchioPlant(paper, damping=[0.3, 0.2], friction=[1.0, 0.5])
    v = np.array([0.004, -0.3])
    assert np.allclose(FrictionModel((0.3, 0.2), (1.0, 0.5)).torque(v), plant.friction_torque(v), rtol=1e-15)
