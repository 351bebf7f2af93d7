"""Bad logs and settings get armtrack's own error, naming what was wrong and the fix, before any
fit runs (issue 20, §4): NaN, time not increasing, a missing joint, too short, a motion that does
not excite, cells that are not numbers, a robot without a URDF, a missing solver."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from armtrack import Robot
from armtrack.errors import (
    ArmtrackError,
    ArmtrackFileNotFoundError,
    ConditionError,
    ConfigError,
    MissingDependencyError,
    NonFiniteError,
    ShapeError,
    UnsupportedRobotError,
)
from armtrack.identify import IdentifySettings, ModelTerms, MotionLog, identify, read_log

NAMES = ("joint1", "joint2")


def _motion(T: float = 6.0, dt: float = 1e-3, still: int | None = None):
    t = np.arange(0.0, T, dt)
    q = np.stack([0.4 * np.sin(1.3 * t) + 0.1 * np.sin(3.1 * t), 0.5 * np.sin(0.9 * t + 1) + 0.2 * np.sin(2.3 * t)], 1)
    if still is not None:
        q[:, still] = 0.2
    tau = np.stack([np.cos(t), np.sin(2 * t)], 1)
    return t, q, tau


def _csv(path: Path, t, q, tau, names=NAMES) -> Path:
    header = ["t", *(f"q[{j}]" for j in names), *(f"tau[{j}]" for j in names)]
    rows = np.column_stack([t, q, tau])
    path.write_text(",".join(header) + "\n" + "\n".join(",".join(f"{x:.12g}" for x in r) for r in rows) + "\n")
    return path


def test_nan_in_a_log_is_refused_with_the_row_and_time():
    t, q, tau = _motion()
    q[1234, 1] = np.nan
    with pytest.raises(NonFiniteError, match=r"q\[joint2\] is nan at row 1235 \(t = 1.234 s\).*cut the run"):
        MotionLog(t, q, tau, NAMES)


def test_time_that_does_not_increase_is_refused(tmp_path):
    t, q, tau = _motion()
    t[500] = t[499]
    path = _csv(tmp_path / "log.csv", t, q, tau)
    with pytest.raises(ConfigError, match=r"time does not increase at row 501.*separate logs"):
        read_log(path, NAMES)


def test_a_missing_joint_column_names_the_columns_the_file_has(tmp_path):
    t, q, tau = _motion()
    path = _csv(tmp_path / "log.csv", t, q, tau, names=("joint1", "elbow"))
    with pytest.raises(ConfigError, match=r"no column 'q\[joint2\]'.*\['q\[joint1\]', 'q\[elbow\]'\].*locked joints"):
        read_log(path, NAMES)


def test_a_log_too_short_is_refused_with_the_fix():
    t, q, tau = _motion(T=0.5)
    with pytest.raises(ConfigError, match=r"too short to identify from: 500 samples over 0.499 s.*armtrack excite"):
        MotionLog(t, q, tau, NAMES)


def test_a_motion_that_does_not_excite_is_refused(paper):
    t, q, tau = _motion(still=1)
    log = MotionLog(t, q, tau, NAMES, source="held.csv")
    with pytest.raises(ConditionError, match=r"held.csv: the motion does not excite.*armtrack excite"):
        identify([log], paper, IdentifySettings(terms=ModelTerms(friction_velocity=0.01)))


def test_cells_that_are_not_plain_numbers_are_refused(tmp_path):
    t, q, tau = _motion()
    path = _csv(tmp_path / "log.csv", t, q, tau)
    lines = path.read_text().splitlines()
    cells = lines[10].split(",")
    cells[2] = "1_0"
    lines[10] = ",".join(cells)
    path.write_text("\n".join(lines) + "\n")
    with pytest.raises(ConfigError, match=r"column 'q\[joint2\]', row 10: cannot read '1_0' as a number"):
        read_log(path, NAMES)


def test_missing_and_wrong_files(tmp_path):
    with pytest.raises(ArmtrackFileNotFoundError, match="log not found"):
        read_log(tmp_path / "nope.csv", NAMES)
    with pytest.raises(ConfigError, match="is a folder"):
        read_log(tmp_path, NAMES)
    (tmp_path / "bin.csv").write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(ArmtrackError):
        read_log(tmp_path / "bin.csv", NAMES)


def test_shapes_and_joint_names_are_checked(paper):
    t, q, tau = _motion()
    with pytest.raises(ShapeError, match=r"tau must have shape \(T, nv\) = \(6000, 2\)"):
        MotionLog(t, q, tau[:, :1], NAMES)
    log = MotionLog(t, q, tau, ("a", "b"))
    with pytest.raises(ConfigError, match="joints \\['a', 'b'\\] are not robot"):
        identify([log], paper)


def test_a_robot_without_a_file_is_refused(paper):
    robot = Robot(paper.model.copy(), name="in-memory")  # built from a Pinocchio model: no URDF, no MJCF
    t, q, tau = _motion()
    with pytest.raises(UnsupportedRobotError, match="writes the identified model back into the robot's file"):
        identify([MotionLog(t, q, tau, robot.joint_names)], robot)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"method": "lasso"}, "method must be one of ols, wls, consistent"),
        ({"cutoff": -1.0}, "cutoff must be a positive frequency"),
        ({"derivatives": "guess"}, "derivatives must be one of filter, given"),
        ({"min_velocity": -0.1}, "min_velocity must be a speed"),
    ],
)
def test_bad_settings(kwargs, match):
    with pytest.raises(ConfigError, match=match):
        IdentifySettings(**kwargs)


def test_bad_friction_velocity():
    with pytest.raises(ConfigError, match="positive speed in rad/s or 'auto'"):
        ModelTerms(friction_velocity=0.0)


def test_a_missing_solver_names_the_extra(paper, monkeypatch):
    """Without cvxpy the consistent fit (when the solver is needed) says how to install it."""
    from armtrack.identify import consistent

    monkeypatch.setitem(sys.modules, "cvxpy", None)
    with pytest.raises(MissingDependencyError, match=r"pip install 'armtrack\[identify\]'"):
        consistent._cvxpy()


@pytest.mark.parametrize("value", ["fast", "nan", "1_0"])
def test_a_min_velocity_that_is_neither_a_speed_nor_auto_names_both(value, capsys):
    """``--min-velocity`` takes a speed (rad/s) or ``auto``; a refusal says so before any work."""
    from armtrack.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["identify", "log.csv", "--robot", "paper_arm", "--min-velocity", value, "--out", "unused"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--min-velocity" in err and "'auto'" in err
