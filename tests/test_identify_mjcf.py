"""``armtrack identify --mjcf`` (issue 20): an MJCF arm simulated by MuJoCo — its own file, whose
link masses, centres of mass, damping, friction loss and armature differ from the controller's
MJCF — is identified from its position and torque log; ``identified.xml`` loads in MuJoCo and in
armtrack and holds exactly the fit; bad robot files are refused with the fix."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from armtrack import BacksteppingController, LinearVelocityObserver, Robot, simulate
from armtrack.cli import main
from armtrack.errors import ArmtrackFileNotFoundError, UnsupportedRobotError, URDFParseError
from armtrack.identify import IdentifySettings, MotionLog, identify
from armtrack.identify.mjcf import moving_bodies
from armtrack.identify.regressor import INERTIAL
from armtrack.models.mjcf import paper_arm_mjcf
from armtrack.parts.identified import load_identified
from armtrack.trajectories import FourierSeries
from motions import random_fourier_at_rest

mujoco = pytest.importorskip("mujoco")
from armtrack.parts.plants.mujoco import MujocoPlant  # noqa: E402 - after the skip

pytestmark = pytest.mark.xdist_group("identify_mjcf")

H = 1e-3
DAMPING, FRICTION, ARMATURE = (0.4, 0.25), (0.8, 0.4), (0.06, 0.03)


def perturbed_mjcf(path) -> None:
    """The paper arm's MJCF with link 1 ×1.2 and link 2 ×0.85 in mass, centres of mass moved 2 cm
    along the link, and the joints' damping, frictionloss and armature written in the file."""
    root = ET.fromstring(paper_arm_mjcf().read_text())
    for body, scale, joint_terms in zip(root.iter("body"), (1.2, 0.85), zip(DAMPING, FRICTION, ARMATURE, strict=True),
                                        strict=True):  # fmt: skip
        inertial = body.find("inertial")
        inertial.set("mass", repr(float(inertial.get("mass")) * scale))
        inertial.set("pos", "0 0.27 0")
        joint = body.find("joint")
        for key, value in zip(("damping", "frictionloss", "armature"), joint_terms, strict=True):
            joint.set(key, repr(value))
    path.write_text(ET.tostring(root, encoding="unicode"))


def _excitation() -> FourierSeries:
    return random_fourier_at_rest(21, [0.4, -0.6], 0.2, 3, decaying=True)


@pytest.fixture(scope="module")
def cycle(tmp_path_factory):
    """The true arm's log written as a CSV, identified by the command line with --mjcf."""
    folder = tmp_path_factory.mktemp("mjcf")
    true_file = folder / "true_arm.xml"
    perturbed_mjcf(true_file)
    nominal = Robot.from_mjcf(paper_arm_mjcf())
    plant = MujocoPlant(Robot.from_mjcf(true_file))  # damping, frictionloss, armature: the file's own
    traj = _excitation()
    res = simulate(nominal, traj, BacksteppingController(nominal, 5, 60), LinearVelocityObserver(nominal, 60),
                   plant=plant, mode="sampled", rate=1 / H, t_final=15.0, q0=traj.evaluate(0)[0],
                   check_stability=False)  # fmt: skip
    log = folder / "log.csv"
    columns = {"t": res.t, **{f"q[{j}]": res.q[:, i] for i, j in enumerate(nominal.joint_names)},
               **{f"tau[{j}]": res.tau[:, i] for i, j in enumerate(nominal.joint_names)}}  # fmt: skip
    np.savetxt(log, np.column_stack(list(columns.values())), delimiter=",", header=",".join(columns), comments="")
    out = folder / "identified"
    code = main(["identify", str(log), "--mjcf", str(paper_arm_mjcf()), "--torque-shift", str(H / 2),
                 "--out", str(out)])  # fmt: skip
    assert code == 0
    # the same fit in Python, for the standard parameters the file must hold
    settings = IdentifySettings(torque_shift=H / 2)
    result = identify([MotionLog(res.t, res.q, res.tau, nominal.joint_names)], nominal, settings)
    return out, result, plant


def test_the_log_gives_the_true_joint_terms(cycle):
    out, _, _ = cycle
    joints = json.loads((out / "identification.json").read_text())["joints"]
    b = [joints[j]["damping"] for j in ("joint1", "joint2")]
    f = [joints[j]["friction"] for j in ("joint1", "joint2")]
    a = [joints[j]["armature"] for j in ("joint1", "joint2")]
    assert np.allclose(f, FRICTION, rtol=0.05)
    assert np.allclose(b, DAMPING, atol=0.05)
    assert abs(a[1] - ARMATURE[1]) < 0.005  # I_a,1 shares a base parameter with link 1's I_xx


def test_the_written_file_loads_in_mujoco_with_the_fit(cycle):
    out, _, _ = cycle
    info = json.loads((out / "identification.json").read_text())
    assert info["identified_mjcf"] == "identified.xml" and "mjcf_sha256" in info["robot"]
    rows = info["fit_rows"]
    assert rows["min_velocity"] == "auto" and 0 < rows["used"] < rows["total"]
    model = mujoco.MjModel.from_xml_path(str(out / "identified.xml"))
    pi = info["standard_parameters"]
    for name in ("joint1", "joint2"):
        dof = model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)]
        assert model.dof_damping[dof] == pytest.approx(pi[f"{name}.damping"], rel=1e-15)
        assert model.dof_frictionloss[dof] == pytest.approx(pi[f"{name}.friction"], rel=1e-15)
        assert model.dof_armature[dof] == pytest.approx(pi[f"{name}.armature"], rel=1e-15)
    for body in ("link1", "link2"):
        b = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, model.body_iquat[b])
        R = R.reshape(3, 3)
        # the paper arm's joints sit at their body's origin: joint frame = body frame
        written = pin.Inertia(model.body_mass[b], model.body_ipos[b], R @ np.diag(model.body_inertia[b]) @ R.T)
        fitted = np.array([pi[f"{body}.{k}"] for k in INERTIAL])
        assert np.allclose(written.toDynamicParameters(), fitted, rtol=1e-9, atol=1e-12)


def test_the_written_file_loads_in_armtrack_and_predicts_like_the_fit(cycle):
    out, result, _ = cycle
    ident = load_identified(out)
    assert ident.robot.mjcf_path.name == "identified.xml"
    info = ident.info["standard_parameters"]
    pi = np.array([info[n] for n in result.regressor.names])
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, v, a = rng.uniform(-2, 2, 2), rng.standard_normal(2), rng.standard_normal(2)
        Y = pin.computeJointTorqueRegressor(ident.robot.model, ident.robot.model.createData(), q, v, a)
        expected = Y @ pi[:20] + np.asarray(ident.armature) * a  # RNEA of the written bodies + I_a q̈
        assert np.allclose(ident.robot.inverse_dynamics(q, v, a), expected, rtol=1e-12, atol=1e-12)
    assert np.allclose(ident.friction.coulomb, [info["joint1.friction"], info["joint2.friction"]], rtol=1e-15)


def test_the_python_fit_is_the_command_lines(cycle):
    out, result, _ = cycle
    pi = json.loads((out / "identification.json").read_text())["standard_parameters"]
    assert np.allclose([pi[n] for n in result.regressor.names], result.pi, rtol=1e-9, atol=1e-12)


def test_own_inertia_in_the_joint_frame(tmp_path):
    """A joint away from its body's origin, a rotated inertia: the body's own parameters in the
    joint frame are the MuJoCo body's moved by −p_j, equal to Pinocchio's body of that joint."""
    xml = """<mujoco model="offset"><compiler angle="radian"/><worldbody>
      <body name="b1" pos="0.1 0.2 0.3" quat="0.9 0.1 0.2 0.3">
        <joint name="j1" pos="0.05 -0.02 0.01" axis="0.3 0.5 0.8" range="-2 2"/>
        <inertial pos="0.1 0.05 -0.02" quat="0.7 0.2 0.1 0.4" mass="2" diaginertia="0.07 0.05 0.03"/>
      </body></worldbody></mujoco>"""
    path = tmp_path / "offset.xml"
    path.write_text(xml)
    robot = Robot.from_mjcf(path)
    (body,) = moving_bodies(path, robot.joint_names)
    assert body.link == "b1"
    assert np.allclose(body.own, robot.model.inertias[1].toDynamicParameters(), rtol=1e-12, atol=1e-14)


def test_missing_mjcf_is_refused_before_any_log_is_read(tmp_path, capsys):
    code = main(["identify", str(tmp_path / "nothing.csv"), "--mjcf", str(tmp_path / "arm.xml"),
                 "--out", str(tmp_path / "out")])  # fmt: skip
    err = capsys.readouterr().err
    assert code != 0 and "MJCF file not found" in err and "arm.xml" in err
    assert not (tmp_path / "out").exists()
    with pytest.raises(ArmtrackFileNotFoundError, match="MJCF file not found"):
        Robot.from_mjcf(tmp_path / "arm.xml")


def test_floating_base_is_refused(tmp_path, capsys):
    path = tmp_path / "floating.xml"
    path.write_text(paper_arm_mjcf().read_text().replace('<joint name="joint1"/>', '<freejoint name="base"/>'))
    code = main(["identify", str(tmp_path / "log.csv"), "--mjcf", str(path), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code != 0 and "fixed-base" in err
    with pytest.raises(UnsupportedRobotError, match="fixed-base"):
        Robot.from_mjcf(path)


def test_unnamed_moving_body_is_refused(tmp_path):
    path = tmp_path / "unnamed.xml"
    path.write_text(paper_arm_mjcf().read_text().replace('<body name="link2" pos="0 0.5 0">', '<body pos="0 0.5 0">'))
    robot = Robot.from_mjcf(path)
    with pytest.raises(URDFParseError, match=r"unnamed <body>.*name it"):
        moving_bodies(path, robot.joint_names)
