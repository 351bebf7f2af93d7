"""The drive's checks without a robot: armtrack's model of the FR3 against franky-sim's own
Pinocchio model, the refusal with numbers, the safety limits, the command shaping, the monitor."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from armtrack.drive.model import Load, check_against_driver, check_postures, save_model, urdf_with_load
from armtrack.drive.safety import Monitor, SafetyError, SafetyLimits, check_reference, check_start, shape_command
from armtrack.errors import ConditionError, ConfigError, URDFParseError
from armtrack.trajectories import Sinusoid

franky_sim = pytest.importorskip("franky_sim")
FR3_URDF = Path(franky_sim.__file__).parent / "assets" / "fr3_clean.urdf"
START = np.array([0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785])
# franky-sim's end-effector (RobotParameters defaults): 0.73 kg at (−0.01, 0, 0.03) m on link8
EE = Load(0.73, np.array([-0.01, 0.0, 0.03]), np.diag([0.001, 0.0025, 0.0017]))


@pytest.fixture(scope="module")
def fr3(tmp_path_factory):
    return save_model(FR3_URDF.read_text(), EE, tmp_path_factory.mktemp("fr3") / "robot.urdf")


def _reference_model():
    """franky-sim's own construction: the URDF, the load's inertia added to link8's joint."""
    model = pin.buildModelFromUrdf(str(FR3_URDF))
    frame = model.frames[model.getFrameId("link8")]
    model.inertias[frame.parentJoint] += frame.placement.act(pin.Inertia(EE.mass, EE.com, EE.inertia))
    return model, model.createData()


def test_model_with_load_equals_the_simulators_model(fr3):
    model, data = _reference_model()
    rng = np.random.default_rng(3)
    for _ in range(20):
        theta = fr3.to_coordinates(fr3.random_configuration(rng))
        M_ref = pin.crba(model, data, theta)
        M_ref = np.triu(M_ref) + np.triu(M_ref, 1).T
        np.testing.assert_allclose(fr3.mass_matrix(theta), M_ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(fr3.gravity(theta), pin.computeGeneralizedGravity(model, data, theta), atol=1e-11)
    # the load matters: 0.73 kg on the flange changes G on joint 2 by several N·m
    bare = pin.buildModelFromUrdf(str(FR3_URDF))
    g_bare = pin.computeGeneralizedGravity(bare, bare.createData(), START + 0.5)
    assert abs(fr3.gravity(START + 0.5)[1] - g_bare[1]) > 1.0


def test_check_against_driver_accepts_and_refuses_with_numbers(fr3):
    model, data = _reference_model()

    def mass(theta):
        M = pin.crba(model, data, np.asarray(theta))
        return np.triu(M) + np.triu(M, 1).T

    def gravity(theta):
        return pin.computeGeneralizedGravity(model, data, np.asarray(theta))

    postures = check_postures(fr3, START)
    assert len(postures) == 4
    info = check_against_driver(fr3, mass, gravity, postures)
    assert info["mass_rel_diff"] < 1e-12 and info["gravity_checked"] == 4
    zero = check_against_driver(fr3, mass, lambda th: np.zeros(7), postures)
    assert zero["gravity_checked"] == 0  # a driver reporting G = 0 (franky-sim) is not compared
    with pytest.raises(ConditionError, match=r"mass matrix at q = .*‖M_armtrack − M_robot‖ / ‖M_robot‖ = 0\.0(09|1)"):
        check_against_driver(fr3, lambda th: 1.01 * mass(th), gravity, postures)
    with pytest.raises(ConditionError, match=r"gravity torque disagrees .* relative difference 0\.0"):
        check_against_driver(fr3, mass, lambda th: 1.05 * gravity(th), postures)


def test_urdf_with_load_refuses_a_urdf_without_the_flange():
    with pytest.raises(URDFParseError, match=r"no flange link 'link8'; its links are \['a'\]"):
        urdf_with_load('<robot name="x"><link name="a"/></robot>', EE)
    with pytest.raises(URDFParseError, match="not valid XML"):
        urdf_with_load("<robot", EE)


def test_reference_checks(fr3):
    limits = SafetyLimits()
    ok = check_reference(fr3, Sinusoid(offset=START, amplitude=0.1, frequency=0.2), 10.0, limits)
    # q̇_d ≤ 0.1·2π·0.2 = 0.1257 rad/s against 2.62 (joints 1–4) → 4.8 %
    assert ok["max_velocity_fraction"] == pytest.approx(0.1 * 2 * np.pi * 0.2 / 2.62, rel=1e-3)
    fast = Sinusoid(offset=START, amplitude=0.2, frequency=1.5)  # 1.885 rad/s > 0.5 × 2.62
    msg = r"refused before moving: .* joint 'joint1' at 1\.88\d+ rad/s .* 0\.5 × its limit 2\.62"
    with pytest.raises(SafetyError, match=msg):
        check_reference(fr3, fast, 2.0, limits)
    near = START.copy()
    near[3] = -0.15  # joint4's upper limit is −0.1169: within the 0.05 rad margin
    with pytest.raises(SafetyError, match=r"joint 'joint4' to -0\.1\d+ rad .* within 0\.05 rad of its limits"):
        check_reference(fr3, Sinusoid(offset=near, amplitude=0.01, frequency=0.2), 2.0, limits)
    with pytest.raises(SafetyError, match=r"needs .* N·m on joint 'joint2' .* above 0\.1 × its effort limit 87"):
        slow = Sinusoid(offset=START, amplitude=0.1, frequency=0.2)
        check_reference(fr3, slow, 2.0, SafetyLimits(torque_fraction=0.1))
    with pytest.raises(SafetyError, match=r"stands 0\.400 rad from the reference's start on joint 'joint3'"):
        check_start(fr3, START + np.array([0, 0, 0.4, 0, 0, 0, 0]), START, limits)
    assert check_start(fr3, START + 0.01, START, limits) == pytest.approx(0.01)


def test_safety_limits_table():
    assert SafetyLimits.from_table({"max_tracking_error": 0.1}).max_tracking_error == 0.1
    with pytest.raises(ConfigError, match=r"unknown key 'max_traking_error'.*did you mean 'max_tracking_error'"):
        SafetyLimits.from_table({"max_traking_error": 0.1})
    with pytest.raises(ConfigError, match=r"velocity_fraction must lie in \(0, 1\], got 2"):
        SafetyLimits(velocity_fraction=2.0)
    with pytest.raises(ConfigError, match=r"\[drive\] max_delta_tau must be a finite number, got str 'a'"):
        SafetyLimits(max_delta_tau="a")


def test_shape_command_clips_then_removes_gravity_then_limits_the_rate():
    effort = np.array([87.0, 12.0])
    g = np.array([10.0, -1.0])
    u, at = shape_command(np.array([100.0, 0.5]), g, np.array([76.5, 1.0]), effort, 1.0)
    # τ_sat = (87, 0.5); τ_sat − G = (77, 1.5); within ±1 of (76.5, 1.0) → (77, 1.5)
    np.testing.assert_allclose(u, [77.0, 1.5])
    assert at
    u, at = shape_command(np.array([20.0, 0.5]), g, np.zeros(2), effort, 1.0)
    np.testing.assert_allclose(u, [1.0, 1.0])  # (10, 1.5) limited to one N·m per sample
    assert not at


def test_monitor_conditions():
    lim = SafetyLimits(max_tracking_error=0.05, max_saturation_time=0.003, max_missed_deadlines=2)
    q, tau = np.zeros(7), np.zeros(7)
    m = Monitor(lim, 1000.0)
    assert m.check(q, tau, 0.01, 1e-3, 1e-4, False) is None
    assert "NaN" in m.check(q, np.full(7, np.nan), 0.01, 1e-3, 1e-4, False)
    assert "0.0600 rad above max_tracking_error = 0.05" in m.check(q, tau, 0.06, 1e-3, 1e-4, False)
    m = Monitor(lim, 1000.0)
    assert [m.check(q, tau, 0.0, 1e-3, 1e-4, True) is None for _ in range(3)] == [True, True, False]
    m = Monitor(lim, 1000.0)
    late = [m.check(q, tau, 0.0, 2e-3, 1e-4, False) for _ in range(3)]
    assert late[:2] == [None, None] and "3 late samples in a row" in late[2]
    m = Monitor(lim, 1000.0)
    assert "late samples" in [m.check(q, tau, 0.0, 1e-3, 2e-3, False) for _ in range(3)][2]
    # a simulator on its own clock waits for a late step: counted, never an abort
    m = Monitor(lim, 1000.0, deadlines=False)
    assert [m.check(q, tau, 0.0, 2e-3, 2e-3, False) for _ in range(10)] == [None] * 10 and m.late_total == 10
    assert "above max_tracking_error" in m.check(q, tau, 0.06, 1e-3, 1e-4, False)  # the other conditions hold


# ---------------------------------------------------------------------- the command, before any connection
EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "drive_fr3.toml"


def _file(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "exp.toml"
    path.write_text(text)
    return path


def test_drive_refuses_bad_files_before_connecting(tmp_path, capsys):
    from armtrack.cli import main

    base = EXAMPLE.read_text()
    # nothing listens on 127.0.0.77: each of these must fail before franky is asked to connect
    cases = {
        '[robot]\nexample = "panda"\n' + base: "remove \\[robot\\]: armtrack drive builds its model",
        base.replace('mode = "sampled"', 'mode = "continuous"'): "a drive is a sampled loop",
        base.replace("move_speed = 0.1", "move_sped = 0.1"): "unknown key 'move_sped'.*did you mean 'move_speed'",
        base.replace("friction_velocity_scale = 0.005", "friction_velocity_scale = -1.0"): "must be positive",
    }
    for text, message in cases.items():
        assert main(["drive", str(_file(tmp_path, text)), "--franka", "127.0.0.77"]) == 2
        err = capsys.readouterr().err
        assert re.search(message, err), err


def test_drive_never_replaces_a_log_without_force(tmp_path, capsys):
    from armtrack.cli import main

    out = tmp_path / "out"
    out.mkdir()
    (out / "trajectory.csv").write_text("keep me")
    assert main(["drive", str(EXAMPLE), "--franka", "127.0.0.77", "--out", str(out)]) == 2
    assert "trajectory.csv already exists; pass --force to replace" in capsys.readouterr().err
    assert (out / "trajectory.csv").read_text() == "keep me"


def test_sim_clock_applies_to_the_simulator_only(tmp_path, capsys):
    from armtrack.cli import main

    assert main(["drive", str(EXAMPLE), "--franka", "127.0.0.77", "--sim-clock", "realtime"]) == 2
    assert "--sim-clock sets the clock of franky-sim: use it with --franka-sim" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # argparse: an unknown clock
        main(["drive", str(EXAMPLE), "--franka-sim", "--sim-clock", "fast"])
    assert "invalid choice: 'fast'" in capsys.readouterr().err
