"""Hostile inputs: wrong types at the API, numbers Python's ``float`` reads too generously,
files that are not what they claim to be. Each is refused with an armtrack error naming the
argument (or file) and what was expected, before any work; no message echoes a file's content."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from armtrack import BacksteppingController, LinearVelocityObserver, Robot, simulate
from armtrack.cli import main
from armtrack.errors import ArmtrackError, ConfigError, GainError, TrajectoryError
from armtrack.experiment import experiment_from_dict, load_experiment, parse_gains, resolve_gain
from armtrack.gains import Gain
from armtrack.trajectories import Sinusoid, Spline, Trajectory, paper_case
from armtrack.trajectories.spec import parse_trajectory

PAPER_TOML = """\
[robot]
example = "paper_arm"
[trajectory]
family = "paper1"
[simulation]
t_final = 2.0
"""


class Custom(Trajectory):
    """A user's trajectory: ``q_d = fn(t)`` for a 2-joint arm, derivatives 0."""

    def __init__(self, fn) -> None:
        self.fn = fn

    @property
    def n(self) -> int:
        return 2

    def evaluate(self, t: float):
        q = self.fn(t)
        return q, np.zeros_like(q), np.zeros_like(q)

    def velocity_bound(self, t0: float, t1: float) -> float:
        return 0.0


# ---------------------------------------------------------------------- simulate() argument types
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"t_final": "10"}, r"t_final must be a positive number of seconds, got str '10'"),
        ({"t_final": True}, r"t_final must be a positive number of seconds, got bool True"),
        ({"t_final": np.array([1.0, 2.0])}, r"t_final must be a positive number of seconds, got ndarray"),
        ({"t_final": 1 + 2j}, r"t_final must be a positive number of seconds \(a real number\), got complex"),
        ({"t_final": float("inf")}, r"t_final must be a positive number of seconds, a finite number; got inf"),
        ({"t_final": -1.0}, r"t_final must be a positive number of seconds, got -1"),
        ({"mode": "Sampled"}, r"mode must be one of \('continuous', 'sampled'\), got 'Sampled'"),
        ({"mode": ["sampled"]}, r"mode must be one of .*got \['sampled'\]"),
        ({"mode": "sampled", "output_dt": float("nan")}, r"output_dt must be .*a finite number; got nan"),
        ({"mode": "sampled", "rate": "1000"}, r"rate must be a positive frequency in Hz \(a number\), got str"),
        ({"mode": "sampled", "substeps": True}, r"substeps must be an integer ≥ 1, got bool True"),
        ({"mode": "sampled", "substeps": 0}, r"substeps must be an integer ≥ 1, got 0"),
        ({"velocity_bound": "big"}, r"velocity_bound must be a positive speed in rad/s \(a number\), got str 'big'"),
        ({"velocity_bound": float("nan")}, r"velocity_bound must be .*a finite number; got nan"),
        ({"output_dt": None, "atol": "1e-9"}, r"atol must be the solver's absolute tolerance \(a number\), got str"),
        ({"sensor": "encoder"}, r"sensor must be an Encoder \(armtrack.Encoder\) or None, got str 'encoder'"),
    ],
)
def test_simulate_argument_types(paper: Robot, kwargs: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        simulate(paper, paper_case(1), **{"t_final": 0.05, **kwargs})


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (("arm", "traj", 30, None), r"controller must be a Controller \(e.g. Backstepping.*\) or None, got int 30"),
        (("arm", "traj", None, "L_d=30"), r"observer must be an Observer .*got str 'L_d=30'"),
        (("arm", None, None, None), r"trajectory must be a Trajectory \(armtrack.trajectories\), got NoneType None"),
        (("paper_arm", "traj", None, None), r"robot must be a Robot \(Robot.from_urdf.*got str 'paper_arm'"),
        (("arm", lambda t: t, None, None), r"trajectory must be a Trajectory .*got function"),
    ],
)
def test_simulate_component_types(paper: Robot, args: tuple, match: str) -> None:
    named = {"arm": paper, "traj": paper_case(1)}
    robot, traj, ctrl, obs = (named.get(a, a) if isinstance(a, str) and a in named else a for a in args)
    with pytest.raises(ConfigError, match=match):
        simulate(robot, traj, ctrl, obs, t_final=0.05)


def test_locked_joints_must_be_names(paper: Robot) -> None:
    with pytest.raises(ConfigError, match=r"locked_joints must be a joint name, a list of joint names .*got int 42"):
        Robot.from_urdf(paper.urdf_path, locked_joints=42)
    with pytest.raises(ConfigError, match=r"locked_joints: joint names must be strings, got int 1"):
        Robot.from_urdf(paper.urdf_path, locked_joints=[1])
    with pytest.raises(ConfigError, match=r"locked_joints: joint names must be strings, got NoneType None"):
        Robot.from_urdf(paper.urdf_path, locked_joints={None: 0.1})


@pytest.mark.parametrize(
    "value", [True, np.bool_(False), [True, 30.0], np.array([True, True]), [[True, 0.0], [0.0, 1.0]]]
)
def test_a_boolean_is_not_a_gain(paper: Robot, value: object) -> None:
    with pytest.raises(GainError, match=r"gain K1 must be a number, a vector or a matrix of numbers; got .*boolean"):
        BacksteppingController(paper, K1=value)
    with pytest.raises(GainError, match=r"gain L_d must be .*boolean"):
        LinearVelocityObserver(paper, L_d=value)
    with pytest.raises(GainError, match=r"gain Lambda1 must be .*boolean"):
        Gain.of(value, 2, "Lambda1")


# ---------------------------------------------------------------------- custom trajectories
def test_custom_trajectory_returning_nan_is_refused_before_the_run(paper: Robot) -> None:
    late_nan = Custom(lambda t: np.array([0.1, np.nan if t > 0.03 else 0.1]))
    for mode in ("sampled", "continuous"):
        with pytest.raises(TrajectoryError, match=r"returns q_d\[1\] = nan at t = 0\.03\d* s; a reference must"):
            simulate(paper, late_nan, mode=mode, t_final=0.05)
    # also without the limit check (its grid would catch it): the reference's own probes do
    with pytest.raises(TrajectoryError, match=r"returns q_d\[1\] = nan at t = 0\.03\d* s"):
        simulate(paper, late_nan, mode="sampled", t_final=0.05, check_limits=False)


@pytest.mark.parametrize(
    ("fn", "match"),
    [
        (lambda t: np.zeros(3), r"evaluate\(0\) returned q_d of shape \(3,\), expected \(2,\)"),
        (lambda t: np.zeros((2, 1)), r"evaluate\(0\) returned q_d of shape \(2, 1\), expected \(2,\)"),
        (lambda t: np.array(["a", "b"]), r"evaluate\(0\) returned a non-numeric q_d"),
    ],
)
def test_custom_trajectory_of_the_wrong_shape(paper: Robot, fn, match: str) -> None:
    with pytest.raises(TrajectoryError, match=match):
        simulate(paper, Custom(fn), mode="sampled", t_final=0.05)


def test_custom_trajectory_returning_two_arrays(paper: Robot) -> None:
    class Two(Custom):
        def evaluate(self, t: float):
            return np.zeros(2), np.zeros(2)

    with pytest.raises(TrajectoryError, match=r"evaluate\(0\) must return three arrays \(q_d, q̇_d, q̈_d\), got tuple"):
        simulate(paper, Two(None), t_final=0.05)


# ---------------------------------------------------------------------- numbers in text
@pytest.mark.parametrize("text", ["0_1", "５", "0.1.2", "1e", "0x10", "--1", "1 2", "٣"])
def test_trajectory_spec_numbers_are_plain_decimals(paper: Robot, text: str) -> None:
    with pytest.raises(ConfigError, match=r"key 'amplitude': cannot read .* as a number; write a plain decimal"):
        parse_trajectory(f"sinusoid:amplitude={text}", paper)


def test_plain_decimals_are_still_read(paper: Robot) -> None:
    traj = parse_trajectory("sinusoid:amplitude= 1.5e-1 ;+.2,frequency=2.", paper)
    assert isinstance(traj, Sinusoid)
    np.testing.assert_array_equal(traj.amplitude, [0.15, 0.2])
    np.testing.assert_array_equal(traj.frequency, [2.0, 2.0])


def test_gain_text_is_read_strictly(paper: Robot) -> None:
    with pytest.raises(ConfigError, match=r"gain K1: cannot read '3_0' as a number"):
        resolve_gain("K1", parse_gains("K1=3_0")["K1"], paper, paper.neutral())


def test_cli_numbers_are_read_strictly(capsys: pytest.CaptureFixture[str]) -> None:
    for argv in (["paper", "--t-final", "1_0"], ["track", "--robot", "paper_arm", "--trajectory", "paper1",
                                                  "--rate", "１０００"]):  # fmt: skip
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == 2
        assert "cannot read" in capsys.readouterr().err


# ---------------------------------------------------------------------- waypoint CSV files
def test_csv_that_is_a_device_is_refused_without_reading(paper: Robot) -> None:
    with pytest.raises(ConfigError, match=r"waypoint CSV file '/dev/zero' is not a regular file \(a device"):
        parse_trajectory("spline:csv=/dev/zero", paper)


def test_csv_that_is_a_fifo_is_refused_without_opening(tmp_path: Path) -> None:
    fifo = tmp_path / "waypoints.csv"
    os.mkfifo(fifo)  # opening it for reading would block until a writer comes
    with pytest.raises(ConfigError, match=r"is not a regular file \(a device, pipe or socket\)"):
        Spline.from_csv(fifo)


def test_csv_that_is_a_folder(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"waypoint CSV file .* is a folder; give the file itself"):
        Spline.from_csv(tmp_path)


def test_csv_too_large_is_refused_from_its_size(tmp_path: Path) -> None:
    big = tmp_path / "big.csv"
    with big.open("wb") as fh:  # a sparse file: no disk space is used
        fh.truncate(17 * 2**20)
    with pytest.raises(ConfigError, match=r"big.csv' is 17.0 MiB; the limit is 16 MiB"):
        Spline.from_csv(big)


def test_csv_errors_do_not_echo_the_file(tmp_path: Path) -> None:
    secret = tmp_path / "passwd"
    secret.write_text("root:x:0:0:root:/root:/bin/bash\ndaemon:x:1:1:daemon:/usr/sbin\n")
    with pytest.raises(TrajectoryError, match=r"header must be 't' .*its first column is a 31-character value") as info:
        Spline.from_csv(secret)
    assert "root:x" not in str(info.value) and "/bin/bash" not in str(info.value)
    token = "hunter2-correct-horse-battery-staple-and-more"
    leak = tmp_path / "leak.csv"
    leak.write_text(f"t,j1\n0,{token}\n")
    with pytest.raises(TrajectoryError, match=r"row 1 \(line 2\), column 'j1': cannot read 'hunter2-c.*' as a") as info:
        Spline.from_csv(leak)
    assert token not in str(info.value)
    cols = tmp_path / "cols.csv"
    cols.write_text("t," + ",".join(f"c{i}" for i in range(40)) + "\n" + ",".join(["0"] * 41) + "\n")
    with pytest.raises(TrajectoryError, match=r"joint columns \['c0', .*'c11', \.\.\.\] do not match") as info:
        Spline.from_csv(cols, joint_names=["joint1", "joint2"])
    assert "c39" not in str(info.value)


def test_csv_that_is_not_text(tmp_path: Path) -> None:
    binary = tmp_path / "image.csv"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00\x00")
    with pytest.raises(TrajectoryError, match=r"image.csv: not UTF-8 text \(byte \d+\)"):
        Spline.from_csv(binary)


def test_csv_cells_are_read_strictly(tmp_path: Path) -> None:
    csv = tmp_path / "w.csv"
    csv.write_text("t,j1\n0,0\n1,0_5\n")
    with pytest.raises(TrajectoryError, match=r"row 2 \(line 3\), column 'j1': cannot read '0_5' as a number"):
        Spline.from_csv(csv)


# ---------------------------------------------------------------------- experiment files
def test_toml_with_a_byte_order_mark_is_accepted(tmp_path: Path) -> None:
    plain, bom = tmp_path / "plain.toml", tmp_path / "bom.toml"
    plain.write_text(PAPER_TOML, encoding="utf-8")
    bom.write_text(PAPER_TOML, encoding="utf-8-sig")
    assert bom.read_bytes()[:3] == b"\xef\xbb\xbf"
    assert load_experiment(bom).settings() == {**load_experiment(plain).settings(), "source": str(bom)}


@pytest.mark.parametrize("path", ["/dev/zero", "/dev/null"])
def test_toml_that_is_a_device(path: str) -> None:
    with pytest.raises(ConfigError, match=rf"experiment file '{path}' is not a regular file"):
        load_experiment(path)


def test_toml_too_large(tmp_path: Path) -> None:
    big = tmp_path / "big.toml"
    with big.open("wb") as fh:
        fh.truncate(2 * 2**20)
    with pytest.raises(ConfigError, match=r"big.toml' is 2.0 MiB; the limit is 1 MiB"):
        load_experiment(big)


@pytest.mark.parametrize("value", ["nan", "inf", "-inf"])
def test_toml_non_finite_duration(tmp_path: Path, value: str) -> None:
    path = tmp_path / "exp.toml"
    path.write_text(PAPER_TOML.replace("t_final = 2.0", f"t_final = {value}"))
    with pytest.raises(ConfigError, match=rf"exp.toml: t_final: {value} is not a finite number"):
        load_experiment(path)


def test_every_refusal_is_an_armtrack_error(paper: Robot) -> None:
    """The classes above also derive from the built-in a caller would catch."""
    with pytest.raises(ValueError):
        simulate(paper, paper_case(1), t_final="10")
    with pytest.raises(ArmtrackError):
        experiment_from_dict({"robot": {"example": "paper_arm"}, "trajectory": {"family": "paper1"},
                              "simulation": {"t_final": 1e300}})  # fmt: skip
