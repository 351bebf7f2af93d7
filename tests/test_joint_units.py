"""Units per joint type (issue 23): a prismatic joint moves in m, m/s and takes N, in figures,
in the command's summary, in limit errors and in the encoder's resolution; revolute joints keep
rad, rad/s, N·m and their numbers.

The arm here is conftest's SLIDE_ARM: a revolute shoulder about the vertical axis carrying a
horizontal slide of travel [0, 0.45] m (neither joint is loaded by gravity)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from armtrack import Robot, simulate
from armtrack.cli import main
from armtrack.errors import ConfigError
from armtrack.models.units import JointUnits, unit
from armtrack.parts.sensors.encoder import Encoder
from armtrack.plotting import plot_errors, plot_torque, plot_tracking
from armtrack.trajectories import Sinusoid


@pytest.fixture(scope="module")
def urdf(slide_arm_urdf: Path) -> Path:
    return slide_arm_urdf


@pytest.fixture(scope="module")
def arm(urdf: Path) -> Robot:
    return Robot.from_urdf(urdf)


@pytest.fixture(scope="module")
def result(arm: Robot):
    reference = Sinusoid(offset=[0.3, 0.2], amplitude=[0.2, 0.1], frequency=0.5)
    return simulate(arm, reference, t_final=1.0, q0=[0.3, 0.2], output_dt=0.01)


def test_the_table_of_units() -> None:
    assert [unit("revolute", q) for q in ("position", "velocity", "effort")] == ["rad", "rad/s", "N·m"]
    assert [unit("prismatic", q) for q in ("position", "velocity", "effort")] == ["m", "m/s", "N"]
    assert unit("continuous", "damping") == "N·m·s/rad" and unit("prismatic", "damping") == "N·s/m"
    mixed = JointUnits(("revolute", "prismatic"))
    assert mixed.common() == "rad, m" and mixed.common("effort", [1]) == "N" and mixed.value(0.45, 1) == "0.45 m"
    assert JointUnits(("revolute", "continuous")).common("velocity") == "rad/s"
    with pytest.raises(KeyError, match="unknown joint quantity 'speed'; known: position"):
        unit("revolute", "speed")


def test_robot_and_result_know_their_joints_units(arm: Robot, result, paper: Robot) -> None:
    assert arm.units.kinds == ("revolute", "prismatic") and result.units == arm.units
    assert result.window(0.5).units == arm.units and result.resample(0.1).units == arm.units
    assert paper.units.common("effort") == "N·m"


def test_figure_axes_carry_each_joints_unit(result) -> None:
    labels = [ax.get_ylabel() for ax in plot_tracking(result).axes]
    assert labels == ["shoulder\n$q$ [rad]", "slide\n$q$ [m]"]
    labels = [ax.get_ylabel() for ax in plot_torque(result).axes]
    assert labels == ["shoulder\n$\\tau$ [N·m]", "slide\n$\\tau$ [N]"]
    top, bottom = plot_errors(result).axes
    assert top.get_ylabel().endswith("[rad, m]") and bottom.get_ylabel().endswith("[rad/s, m/s]")
    only_slide = plot_tracking(result, ax=None, joints=["slide"]).axes[0]
    assert only_slide.get_ylabel() == "slide\n$q$ [m]"


def test_track_prints_newtons_for_the_slide(urdf: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    code = main(["-q", "track", "--urdf", str(urdf), "--trajectory", "sinusoid:offset=0.3;0.2,amplitude=0.2;0.1",
                 "--t-final", "1", "--out", str(out)])  # fmt: skip
    assert code == 0
    text = capsys.readouterr().out
    assert re.search(r"peak \|τ\|: shoulder [\d.e+-]+ N·m, slide [\d.e+-]+ N\n", text), text
    assert re.search(r"max ‖q − q_d‖ over t ≥ 0.5 s: +[\d.e+-]+ rad, m\n", text), text
    summary = json.loads((out / "summary.json").read_text())
    assert summary["settings"]["robot"]["joint_types"] == ["revolute", "prismatic"]


def test_limit_errors_give_metres(arm: Robot, urdf: Path, tmp_path: Path, capsys) -> None:
    code = main(["track", "--urdf", str(urdf), "--trajectory", "sinusoid:offset=0.3;0.4,amplitude=0.1;0.1",
                 "--t-final", "1", "--out", str(tmp_path / "x")])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "joint 'slide'" in err
    assert re.search(r"q_d = 0\.[45]\d* m at t = [\d.]+ s, upper limit 0\.45 m \(limits \[0, 0\.45\] m\)", err), err
    code = main(["track", "--urdf", str(urdf), "--trajectory", "sinusoid:offset=0.3;0.2,amplitude=0;0",
                 "--q0", "0.3;-0.1", "--out", str(tmp_path / "y")])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and "joint 'slide' starts at -0.1 m, outside its limits [0, 0.45] m" in err, err
    code = main(["track", "--urdf", str(urdf), "--trajectory", "sinusoid:offset=0.3;0.2,amplitude=0;0.1,frequency=2",
                 "--out", str(tmp_path / "z")])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2 and re.search(r"\|q̇_d\| = 1\.2\d* m/s at t = [\d.]+ s > 0\.5 m/s \(URDF\)", err), err


def test_encoder_bits_resolve_per_joint_type(arm: Robot, paper: Robot) -> None:
    # revolute: 2π / 2^bits per revolution, as before (the same float); prismatic: 2^bits steps over the travel
    np.testing.assert_array_equal(Encoder.bits(14).resolution_for(paper), [2 * np.pi / 2**14] * 2)
    np.testing.assert_array_equal(Encoder.bits(10).resolution_for(arm), [2 * np.pi / 1024, 0.45 / 1024])
    np.testing.assert_array_equal(Encoder.counts(4096).resolution_for(arm), [2 * np.pi / 4096, 0.45 / 4096])
    # the measured coordinates are whole multiples of each joint's step (plain numpy check)
    rng = np.random.default_rng(3)
    theta = rng.uniform([-2.0, 0.0], [2.0, 0.45], size=(50, 2))
    meas = Encoder.bits(10).measure_coordinates(arm, theta, rng)
    steps = np.array([2 * np.pi / 1024, 0.45 / 1024])
    np.testing.assert_allclose(meas / steps, np.round(meas / steps), atol=1e-9)
    assert np.all(np.abs(meas - theta) <= steps / 2 + 1e-15)
    # an explicit resolution is taken as given (m for the slide)
    np.testing.assert_array_equal(Encoder(resolution=[1e-4, 1e-6]).resolution_for(arm), [1e-4, 1e-6])


def test_encoder_bits_refuse_a_slide_without_travel(slide_arm_urdf: Path, tmp_path: Path) -> None:
    path = tmp_path / "free_slide.urdf"
    path.write_text(slide_arm_urdf.read_text().replace('lower="0" upper="0.45"', 'lower="0" upper="0"'))
    robot = Robot.from_urdf(path)
    message = r"4096 counts over the travel of prismatic joint 'slide', but it has no travel \(limits \[0, 0\] m\)"
    with pytest.raises(ConfigError, match=message + r"; give its step in metres instead \(resolution"):
        Encoder.bits(12).resolution_for(robot)
    with pytest.raises(ConfigError, match="no travel"):  # refused before a run starts
        simulate(robot, Sinusoid(offset=[0.0, 0.0], amplitude=0.0, frequency=1.0), t_final=0.01, mode="sampled",
                 sensor=Encoder.bits(12), check_limits=False)  # fmt: skip
