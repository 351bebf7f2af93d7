"""Experiment files: every shipped example loads and validates, two run to completion, the run
reproduces a direct call of simulate(), and every bad file is refused before anything runs."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from armtrack import BacksteppingController, LinearVelocityObserver, Robot, simulate
from armtrack.errors import (
    ArmtrackError,
    ArmtrackFileNotFoundError,
    ConfigError,
    GainError,
    OverwriteError,
    UnknownNameError,
)
from armtrack.experiment import (
    OUTPUT_FILES,
    Experiment,
    experiment_from_dict,
    load_experiment,
    parse_gains,
    resolve_gain,
    run_experiment,
)
from armtrack.trajectories import Sinusoid, paper_case

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
#: experiment files (compare_*.toml are `armtrack compare` files, checked in test_compare.py;
#: sweep_*.toml are study files, checked in test_sweep.py; drive_*.toml carry a [drive] section,
#: checked in test_drive_checks.py)
EXAMPLE_FILES = sorted(p for p in EXAMPLES.glob("*.toml") if not p.stem.startswith(("compare_", "sweep_", "drive_")))
PANDA_DEFAULT = np.array([0.0, -0.785398, 0.0, -2.35619, 0.0, 1.5707, 0.785398])  # panda.srdf "default"

PAPER = """
[robot]
example = "paper_arm"
[trajectory]
family = "paper2"
[simulation]
t_final = 2.0
"""


def _write(tmp_path: Path, text: str, name: str = "exp.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _raises(tmp_path: Path, text: str, exc: type[ArmtrackError], match: str) -> ArmtrackError:
    with pytest.raises(exc, match=match) as info:
        load_experiment(_write(tmp_path, text))
    return info.value


# ---------------------------------------------------------------------- the shipped examples
def test_the_documented_examples_are_shipped() -> None:
    names = {p.stem for p in EXAMPLE_FILES}
    assert {"paper_arm", "panda", "ur5", "kinova"} <= names


@pytest.mark.parametrize("path", EXAMPLE_FILES, ids=lambda p: p.stem)
def test_every_example_loads_and_validates(path: Path) -> None:
    exp = load_experiment(path)
    assert exp.source == str(path)
    assert exp.trajectory.n == exp.robot.nv
    assert exp.out_dir is not None and exp.out_dir.parent.name == "armtrack-out"
    json.dumps(exp.settings())  # JSON-ready


def test_panda_example_scales_k1_by_the_inertias() -> None:
    exp = load_experiment(EXAMPLES / "panda.toml")
    assert set(exp.robot.locked) == {"panda_finger_joint1", "panda_finger_joint2"}
    assert exp.mode == "sampled"
    q0 = exp.robot.to_configuration(PANDA_DEFAULT + 0.05)  # q0 = "offset:0.05" about the SRDF posture
    np.testing.assert_allclose(exp.initial_state().q, q0, atol=1e-12)
    expected = 30.0 * np.diag(np.diag(exp.robot.mass_matrix(q0)))
    np.testing.assert_allclose(exp.controller_gains()["K1"].matrix, expected, rtol=1e-12)
    np.testing.assert_allclose(exp.controller_gains()["L_d"].matrix, 30.0 * np.eye(7))


@pytest.mark.slow
def test_panda_example_error_floor_is_the_sampling_lag() -> None:
    """After the transient, the sampled loop's tracking error is the lag of the zero-order hold
    and the Euler observer, first order in the period h: doubling the rate halves it, and the
    continuous loop (h → 0) is far below both."""
    exp = dataclasses.replace(load_experiment(EXAMPLES / "panda.toml"), t_final=8.0, settle_time=6.0)
    # [6, 8] s: the transient (≈ e^(−2t)) is gone, and the window covers one period of |sin| of
    # the 0.25 Hz reference, where the lag peaks
    floor = {
        rate: dataclasses.replace(exp, rate=rate).simulate().metrics(6.0).max_tracking_error for rate in (1e3, 2e3)
    }
    continuous = dataclasses.replace(exp, mode="continuous").simulate().metrics(6.0).max_tracking_error
    assert floor[1e3] < 1e-3  # inside the 1e-3 rad of the tracking requirement
    assert floor[1e3] / floor[2e3] == pytest.approx(2.0, rel=0.1)
    assert continuous < 0.1 * floor[2e3]


def test_paper_example_runs_like_a_direct_simulation(tmp_path: Path) -> None:
    exp = dataclasses.replace(load_experiment(EXAMPLES / "paper_arm.toml"), t_final=2.0, settle_time=1.0)
    result, summary = run_experiment(exp, tmp_path, progress=False)
    robot = Robot.paper_arm()
    direct = simulate(
        robot,
        paper_case(2, 2),
        BacksteppingController(robot, 2.0, 30.0),
        LinearVelocityObserver(robot, 30.0),
        t_final=2.0,
        q0=np.zeros(2),
    )
    np.testing.assert_allclose(result.q, direct.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(result.tau, direct.tau, rtol=0, atol=1e-9)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(OUTPUT_FILES)
    with (tmp_path / "trajectory.csv").open() as fh:
        rows = list(csv.reader(fh))
    header = ["t"] + [f"{f}[{j}]" for j in ("joint1", "joint2") for f in ("q", "q_ref", "v", "v_hat", "tau")]
    assert rows[0] == header
    t = np.array([float(r[0]) for r in rows[1:]])
    np.testing.assert_allclose(t, np.arange(201) * 0.01, atol=1e-12)  # every 0.01 s from 0 to 2 s
    q_ref = np.array([float(r[2]) for r in rows[1:]])
    np.testing.assert_allclose(q_ref, np.sin(t), atol=1e-9)  # Case 2: q_d = sin t
    written = json.loads((tmp_path / "summary.json").read_text())
    assert written == summary
    assert written["settings"]["simulation"]["settle_time"] == written["metrics"]["settle_time"] == 1.0
    assert written["settings"]["gains"]["K1"] == [[30.0, 0.0], [0.0, 30.0]]
    assert written["settings"]["simulation"]["t_final"] == 2.0


def test_ur5_example_runs_through_its_waypoints(tmp_path: Path) -> None:
    exp = dataclasses.replace(load_experiment(EXAMPLES / "ur5.toml"), t_final=2.0)
    result, summary = run_experiment(exp, tmp_path, progress=False)
    with (EXAMPLES / "ur5_waypoints.csv").open() as fh:
        rows = list(csv.reader(fh))
    names, first, second = rows[0][1:], rows[1], rows[2]
    assert float(first[0]) == 0.0 and float(second[0]) == 2.0
    for j, name in enumerate(names):  # the reference passes through the waypoints, matched by name
        k = result.joint_names.index(name)
        assert result.q_ref[0, k] == pytest.approx(float(first[j + 1]), abs=1e-12)
        assert result.q_ref[-1, k] == pytest.approx(float(second[j + 1]), abs=1e-12)
    # q0 = "offset:0.05": every joint starts 0.05 rad from the first waypoint
    np.testing.assert_allclose(result.q[0] - result.q_ref[0], 0.05, atol=1e-12)
    assert summary["metrics"]["settle_time"] == 1.0  # default min(5, t_final / 2)
    assert summary["metrics"]["max_tracking_error"] < np.linalg.norm(np.full(6, 0.05))


# ---------------------------------------------------------------------- initial state and gains
def test_initial_state_forms() -> None:
    robot = Robot.paper_arm()
    traj = Sinusoid(offset=[0.1, -0.2], amplitude=[0.3, 0.4], frequency=0.5)
    make = lambda **kw: Experiment(robot=robot, trajectory=traj, t_final=1.0, **kw).initial_state()  # noqa: E731
    np.testing.assert_allclose(make().q, [0.1, -0.2])  # "reference": q_d(0)
    np.testing.assert_allclose(make(q0="neutral").q, [0.0, 0.0])
    np.testing.assert_allclose(make(q0="offset:0.05;-0.05").q, [0.15, -0.25])
    np.testing.assert_allclose(make(q0=[0.3, 0.2]).q, [0.3, 0.2])
    np.testing.assert_allclose(make(q0="0.3;0.2").q, [0.3, 0.2])
    # v0 = "reference": q̇_d(0) = a ω = a π rad/s
    np.testing.assert_allclose(make(v0="reference").v, [0.3 * math.pi, 0.4 * math.pi])
    np.testing.assert_allclose(make(v0="zero").v, [0.0, 0.0])
    state = make(q0="offset:0.1", q_hat0="offset:-0.02")  # q̂0 relative to q0
    np.testing.assert_allclose(state.q_hat, [0.18, -0.12])
    with pytest.raises(ConfigError, match=r"q0: unknown value 'start'; valid: 'reference', 'neutral', 'offset:X'"):
        make(q0="start")


def test_parse_and_resolve_gains() -> None:
    robot = Robot.paper_arm()
    q0 = robot.to_configuration([0.3, -0.6])
    assert parse_gains("Lambda1=2, K1=mdiag:30 ,L_d=10;20") == {"Lambda1": "2", "K1": "mdiag:30", "L_d": "10;20"}
    np.testing.assert_allclose(resolve_gain("L_d", "10;20", robot, q0).matrix, np.diag([10.0, 20.0]))
    np.testing.assert_allclose(resolve_gain("K1", [[3.0, 1.0], [1.0, 2.0]], robot, q0).matrix, [[3, 1], [1, 2]])
    # K1 = s_j M_jj(q0); the paper arm's closed form (Table 1): M22 = m2 lc2² + I2,
    # M11 = m1 lc1² + I1 + m2 (l1² + lc2² + 2 l1 lc2 cos q2) + I2
    m, lc, ll, inertia = 5.0, 0.25, 0.5, 0.104
    m11 = m * lc**2 + inertia + m * (ll**2 + lc**2 + 2 * ll * lc * math.cos(-0.6)) + inertia
    m22 = m * lc**2 + inertia
    np.testing.assert_allclose(resolve_gain("K1", "mdiag:30;10", robot, q0).matrix, np.diag([30 * m11, 10 * m22]))


@pytest.mark.parametrize(
    ("text", "exc", "match"),
    [
        ("K=30", ConfigError, r"unknown gain 'K' \(did you mean 'K1'\?\); valid gains: Lambda1, K1, L_d"),
        ("K1", ConfigError, r"'K1' is not NAME=VALUE"),
        ("K1=3,K1=4", ConfigError, r"gain 'K1' is given twice"),
    ],
)
def test_bad_gain_specs(text: str, exc: type[ArmtrackError], match: str) -> None:
    with pytest.raises(exc, match=match):
        parse_gains(text)


def test_mdiag_applies_to_k1_only() -> None:
    robot = Robot.paper_arm()
    with pytest.raises(ConfigError, match=r"gain L_d: 'mdiag:' .* applies to K1 only"):
        resolve_gain("L_d", "mdiag:30", robot, robot.neutral())


# ---------------------------------------------------------------------- the run
def test_refuses_to_overwrite_before_running(tmp_path: Path) -> None:
    exp = load_experiment(_write(tmp_path, PAPER))
    out = tmp_path / "out"
    out.mkdir()
    (out / "tracking.png").write_text("mine")
    with pytest.raises(OverwriteError, match=r"tracking\.png already exists; pass --force .* or choose .*--out DIR"):
        run_experiment(exp, out, progress=False)
    assert sorted(p.name for p in out.iterdir()) == ["tracking.png"]  # nothing else was written
    assert (out / "tracking.png").read_text() == "mine"
    run_experiment(exp, out, overwrite=True, progress=False)
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_FILES)


def test_replace_validates_again() -> None:
    exp = experiment_from_dict(
        {
            "robot": {"example": "paper_arm"},
            "trajectory": {"family": "quintic", "delta": 3.5, "duration": 4.0, "t_start": 2.0},
            "simulation": {"t_final": 1.0},
        }
    )
    assert exp.trajectory.evaluate(1.0)[0][0] == 0.0  # at rest until t = 2 s: inside the limits
    with pytest.raises(ConfigError, match=r"leaves the position limits of joint 'joint1'.*upper limit 3\.14159"):
        dataclasses.replace(exp, t_final=6.0)  # the quintic passes π on its way to 3.5 rad


# ---------------------------------------------------------------------- bad files
def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ArmtrackFileNotFoundError, match=r"experiment file not found: .*nope\.toml"):
        load_experiment(tmp_path / "nope.toml")


def test_invalid_toml(tmp_path: Path) -> None:
    _raises(tmp_path, "[robot\nexample = 1", ConfigError, r"exp\.toml: not a valid TOML file: .*line 1")
    err = _raises(
        tmp_path,
        PAPER.replace('"paper2"', "paper2"),
        ConfigError,
        r"exp\.toml: not a valid TOML file: Invalid value \(at line 5, column 10\) \(text values need double quotes",
    )
    assert isinstance(err.__cause__, Exception) and "\n" not in str(err)


def test_a_file_that_is_not_utf8_text_or_is_a_folder(tmp_path: Path) -> None:
    (tmp_path / "exp.toml").write_bytes(b"\xff\xfe[robot]\n")
    with pytest.raises(ConfigError, match=r"exp\.toml: not a text file in UTF-8 \(byte 0 cannot be decoded\)"):
        load_experiment(tmp_path / "exp.toml")
    (tmp_path / "dir.toml").mkdir()
    with pytest.raises(ConfigError, match=r"dir\.toml is a folder; give the experiment file itself"):
        load_experiment(tmp_path / "dir.toml")


def test_unknown_section_suggests_the_closest(tmp_path: Path) -> None:
    err = _raises(
        tmp_path,
        PAPER + "[simulaton]\nmode = 'sampled'\n",
        ConfigError,
        r"exp\.toml: top level of the file: unknown section \[simulaton\] \(did you mean 'simulation'\?\); "
        r"valid sections: robot, trajectory, gains, initial_state, simulation, output",
    )
    assert "\n" not in str(err)


def test_unknown_key_suggests_the_closest(tmp_path: Path) -> None:
    _raises(
        tmp_path,
        PAPER.replace("t_final = 2.0", "t_finale = 2.0"),
        ConfigError,
        r"\[simulation\]: unknown key 't_finale' \(did you mean 't_final'\?\); valid keys: mode, rate, t_final",
    )
    _raises(tmp_path, PAPER + "[gains]\nk1 = 3\n", ConfigError, r"\[gains\]: unknown key 'k1' \(did you mean 'K1'\?\)")
    _raises(
        tmp_path,
        PAPER.replace('family = "paper2"', 'family = "sinusoid"\nfrequncy = 1.0'),
        ConfigError,
        r"trajectory 'sinusoid': unknown key 'frequncy' \(did you mean 'frequency'\?\); valid keys: offset",
    )


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (("t_final = 2.0", 't_final = "2"'), r"\[simulation\] t_final: expected a number \(s\), got str '2'"),
        (("t_final = 2.0", "t_final = true"), r"\[simulation\] t_final: expected a number \(s\), got bool True"),
        (('family = "paper2"', "family = 2"), r"\[trajectory\] family: expected a string \(one of paper1"),
        (('example = "paper_arm"', "example = ['panda']"), r"\[robot\] example: expected a string"),
        (("[simulation]", "[simulation]\nmode = 1"), r"\[simulation\] mode: expected a string"),
        (("[robot]", "gains = 3\n[robot]"), r"\[gains\] must be a table, got int 3"),
    ],
)
def test_wrong_types_name_the_key(tmp_path: Path, edit: tuple[str, str], match: str) -> None:
    _raises(tmp_path, PAPER.replace(*edit), ConfigError, match)


def test_wrong_gain_type(tmp_path: Path) -> None:
    _raises(tmp_path, PAPER + "[gains]\nK1 = {a = 1}\n", ConfigError, r"\[gains\] K1: expected a number, a list")
    _raises(tmp_path, PAPER + "[gains]\nK1 = [1, 2, 3]\n", ConfigError, r"gain K1: 3 values given, .* 2 moving joints")
    _raises(tmp_path, PAPER + "[gains]\nK1 = [[1, 2], [2, 1]]\n", GainError, r"gain K1 must be positive definite")
    _raises(tmp_path, PAPER + "[gains]\nLambda1 = 'mdiag:2'\n", ConfigError, r"applies to K1 only")


def test_unknown_joint_and_robot(tmp_path: Path) -> None:
    text = '[robot]\nexample = "panda"\nlock = ["panda_finger_joint1", "finger2"]\n[trajectory]\nfamily = "sinusoid"\n'
    _raises(tmp_path, text, UnknownNameError, r"cannot lock joint 'finger2' .* valid names: \['panda_joint1'")
    _raises(
        tmp_path,
        PAPER.replace("paper_arm", "pandas"),
        UnknownNameError,
        r"unknown robot 'pandas' \(did you mean 'panda'\?\); armtrack knows paper_arm, panda, panda_collision, ur3",
    )


def test_robot_section_forms(tmp_path: Path) -> None:
    no_robot = PAPER.replace('example = "paper_arm"', "")
    _raises(tmp_path, no_robot, ConfigError, r"exactly one of 'example' .*, 'urdf' \(a path\) or 'mjcf'")
    _raises(tmp_path, PAPER.replace("[robot]", "[robot]\nurdf = 'a.urdf'"), ConfigError, r"exactly one of")
    _raises(
        tmp_path,
        PAPER.replace("[robot]\n", ""),
        ConfigError,
        r"top level of the file: unknown key 'example'; valid sections: robot, .*; top-level keys: description",
    )
    _raises(tmp_path, "[trajectory]\nfamily = 'paper2'\n", ConfigError, r"needs a \[robot\] section")
    _raises(tmp_path, PAPER.replace("[trajectory]\n", "[traj]\n"), ConfigError, r"unknown section \[traj\]")
    _raises(
        tmp_path,
        PAPER.replace('example = "paper_arm"', 'urdf = "missing.urdf"'),
        ArmtrackFileNotFoundError,
        r"exp\.toml: URDF file not found: .*missing\.urdf",
    )


def test_missing_package_dir_is_named(tmp_path: Path) -> None:
    text = PAPER.replace('example = "paper_arm"', 'urdf = "arm.urdf"\npackage_dirs = ["meshes"]')
    (tmp_path / "arm.urdf").write_text("<robot name='a'/>")
    _raises(
        tmp_path,
        text,
        ArmtrackFileNotFoundError,
        r"exp\.toml: \[robot\] package_dirs \(CLI: --package-dir\): .*meshes is not a folder",
    )


def test_unset_limits_are_pointed_out() -> None:
    # example-robot-data's double pendulum writes <limit lower="0" upper="0"> on both joints
    with pytest.raises(ConfigError, match=r"joint 'joint1'.*limits \[0, 0\].*which usually means its limits were"):
        experiment_from_dict({"robot": {"example": "double_pendulum"}, "trajectory": {"family": "paper2"}})


def test_paths_are_relative_to_the_file(tmp_path: Path) -> None:
    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "wp.csv").write_text("t,joint1,joint2\n0,0.1,0.2\n1,0.3,0.4\n")
    text = PAPER.replace('family = "paper2"', 'family = "spline"\ncsv = "wp.csv"') + '[output]\ndir = "out"\n'
    exp = load_experiment(_write(sub, text))
    np.testing.assert_allclose(exp.trajectory.evaluate(1.0)[0], [0.3, 0.4])
    assert exp.output_dir == sub / "out"


def test_trajectory_leaving_the_limits_is_refused(tmp_path: Path) -> None:
    # q_d = 4 sin(2π·0.25 t) on both joints of the paper arm (limits ±π) reaches π at
    # t* = asin(π/4) / (π/2) ≈ 0.5753 s
    text = PAPER.replace('family = "paper2"', 'family = "sinusoid"\namplitude = 4.0\nfrequency = 0.25')
    t_star = math.asin(math.pi / 4) / (math.pi / 2)
    err = _raises(tmp_path, text, ConfigError, r"leaves the position limits of joint 'joint1': q_d = 3\.14")
    assert f"t = {t_star:.3f}" in str(err) or f"t = {t_star + 1e-3:.3f}" in str(err)
    assert "upper limit 3.14159 rad" in str(err)


def test_initial_state_outside_the_limits(tmp_path: Path) -> None:
    text = PAPER + "[initial_state]\nq0 = [0.0, 3.5]\n"
    _raises(tmp_path, text, ConfigError, r"q0: joint 'joint2' starts at 3\.5 rad, outside its limits \[-3\.14159")
    _raises(tmp_path, PAPER + "[initial_state]\nq0 = {a = 1}\n", ConfigError, r"\[initial_state\] q0: expected a")


@pytest.mark.parametrize(
    ("sim", "match"),
    [
        ("mode = 'hybrid'", r"mode must be one of continuous, sampled, got 'hybrid'"),
        (
            "mode = 'sampled'\nrate = 0.75",
            r"t_final = 2 s is not a whole number of sample periods 1/0.75 s and the nearest \(2\.6666",
        ),
        ("t_final = -1.0", r"t_final must be a positive duration"),
        ("settle_time = 3.0", r"settle_time must lie in \[0, t_final = 2\] s, got 3"),
        ("discretization = 'tustin'", r"discretization must be one of euler, exact"),
    ],
)
def test_bad_simulation_settings(tmp_path: Path, sim: str, match: str) -> None:
    if sim.startswith("t_final"):
        text = PAPER.replace("t_final = 2.0", sim)
    else:
        text = PAPER.replace("[simulation]", f"[simulation]\n{sim}")
    _raises(tmp_path, text, ConfigError, match)
