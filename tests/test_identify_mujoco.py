"""The cycle in simulation (issue 20, §3–4): an arm simulated by MuJoCo whose URDF differs from
the controller's (heavier links, shifted centres of mass, other inertias, joint damping, dry
friction, rotor inertia) is identified from quantised positions and noisy torques, and the
identified model predicts the torque of a *different* motion far better than the nominal URDF."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from armtrack import BacksteppingController, LinearVelocityObserver, Robot, simulate
from armtrack.identify import IdentifySettings, MotionLog, identify
from armtrack.trajectories import FourierSeries, Sinusoid
from motions import random_fourier_at_rest

pytest.importorskip("mujoco")
from armtrack.parts.plants.mujoco import MujocoPlant

# on one worker (`make test` distributes with --dist loadgroup, one test at a time otherwise):
# the MuJoCo identification cycle runs once (its module fixture), not once per worker
pytestmark = pytest.mark.xdist_group("identify_mujoco")

H = 1e-3
BITS, TORQUE_NOISE = 18, 0.02
DAMPING, FRICTION, ARMATURE = [0.4, 0.25], [0.8, 0.4], [0.06, 0.03]


def perturbed_urdf(source: str, path) -> None:
    """The paper arm with link masses ×1.2 and ×0.85, centres of mass moved, inertias ×1.3."""
    root = ET.fromstring(source)
    for link, (scale, dz) in zip(root.findall("link")[1:], ((1.2, 0.02), (0.85, -0.015)), strict=True):
        inertial = link.find("inertial")
        mass = inertial.find("mass")
        mass.set("value", repr(float(mass.get("value")) * scale))
        origin = inertial.find("origin")
        x, y, z = (float(v) for v in origin.get("xyz").split())
        origin.set("xyz", f"{x} {y * 1.1!r} {z + dz!r}")
        inertia = inertial.find("inertia")
        for key in ("ixx", "iyy", "izz"):
            inertia.set(key, repr(float(inertia.get(key)) * 1.3))
    path.write_text(ET.tostring(root, encoding="unicode"))


def _excitation() -> FourierSeries:
    return random_fourier_at_rest(21, [0.4, -0.6], 0.2, 3, decaying=True)


def _log(paper: Robot, plant, traj, seed: int) -> MotionLog:
    res = simulate(paper, traj, BacksteppingController(paper, 5, 60), LinearVelocityObserver(paper, 60),
                   plant=plant, mode="sampled", rate=1 / H, t_final=15.0 if isinstance(traj, FourierSeries) else 10.0,
                   q0=traj.evaluate(0)[0], check_stability=False)  # fmt: skip
    rng = np.random.default_rng(seed)
    step = 2 * np.pi / 2**BITS
    q = np.round(res.q / step) * step
    return MotionLog(res.t, q, res.tau + TORQUE_NOISE * rng.standard_normal(res.tau.shape), paper.joint_names)


@pytest.fixture(scope="module")
def cycle(paper, tmp_path_factory):
    path = tmp_path_factory.mktemp("mujoco") / "perturbed.urdf"
    perturbed_urdf(paper.urdf_path.read_text(), path)
    true_arm = Robot.from_urdf(path)
    plant = MujocoPlant(true_arm, damping=DAMPING, friction=FRICTION, armature=ARMATURE)
    excite = _log(paper, plant, _excitation(), seed=1)
    other = _log(paper, plant, Sinusoid(offset=[0.2, -0.3], amplitude=[0.5, 0.7], frequency=[0.23, 0.31]), seed=2)
    result = identify([excite], paper, IdentifySettings(torque_shift=H / 2))
    return result, result.validate(other)


def test_identified_model_predicts_another_motion(cycle):
    result, validation = cycle
    d = validation.to_dict()
    ident, nominal = d["identified"], d["nominal"]
    assert ident["overall_relative_rms_error"] < 0.02
    assert max(ident["relative_rms_error"]) < 0.05
    assert nominal["overall_relative_rms_error"] > 5 * ident["overall_relative_rms_error"]
    assert result.consistency.ok


def test_friction_and_rotor_inertia_come_from_the_log(cycle):
    result, _ = cycle
    terms = result.joint_terms()
    assert np.allclose(terms["friction"], FRICTION, rtol=0.1)
    assert np.allclose(terms["damping"], DAMPING, atol=0.1)
    assert abs(terms["armature"][1] - ARMATURE[1]) < 0.01
