"""What a command-line user sees: exit codes, remedies, notes, paths (issue 13, §4)."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from armtrack.analysis.empirical import HORIZON_MARGIN, choose_horizon, empirical_region, tail_rate
from armtrack.cli import main
from armtrack.cli._console import EXIT_CODES, for_cli, tidy_path
from armtrack.experiment import load_robot
from armtrack.robot import Robot
from armtrack.trajectories import paper_case

PAPER2 = ["track", "--robot", "paper_arm", "--trajectory", "paper2"]
UNSTABLE = [*PAPER2, "--mode", "sampled", "--rate", "100", "--gains", "K1=400,L_d=400", "--t-final", "2"]
PYTHON_REMEDIES = (".partial", "Robot.from_example(", "LinearVelocityObserver(", "overwrite=True", "armtrack.analysis")


def _no_python_remedy(text: str) -> None:
    for phrase in PYTHON_REMEDIES:
        assert phrase not in text, phrase


def test_exit_codes_are_distinct_and_documented(capsys) -> None:
    assert len(set(EXIT_CODES)) == len(EXIT_CODES) == 9
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    for code, meaning in EXIT_CODES.items():
        assert f"{code:>3}  {meaning}" in out


def test_divergence_exits_3_with_the_command_line_remedy(tmp_path: Path, capsys) -> None:
    assert main([*UNSTABLE, "--out", str(tmp_path / "out")]) == 3
    err = capsys.readouterr().err
    assert "error: simulation diverged at t = " in err and "Nothing was written." in err
    assert "--discretization exact" in err and "--gains K1=mdiag:30" in err
    _no_python_remedy(err)
    # the sampled-loop warning: one line, not Python's "file:line: Category: message" format
    (warning,) = [line for line in err.splitlines() if line.startswith("warning:")]
    assert "predicted UNSTABLE at 100 Hz" in warning and "SampledLoopWarning" not in err
    assert not (tmp_path / "out").exists()


def test_bad_input_exits_2_and_a_missing_urdf_points_to_robot(tmp_path: Path, capsys) -> None:
    assert main(["track", "--urdf", str(tmp_path / "nope.urdf"), "--trajectory", "paper1"]) == 2
    err = capsys.readouterr().err
    assert "use --robot NAME for example-robot-data robots" in err
    _no_python_remedy(err)


def test_existing_output_tells_the_user_about_force(tmp_path: Path, capsys) -> None:
    argv = [*PAPER2, "--t-final", "1", "--out", str(tmp_path)]
    assert main(argv) == 0
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "pass --force to replace" in err
    _no_python_remedy(err)


def test_certify_strict_exits_4_when_not_certified(tmp_path: Path, capsys) -> None:
    argv = ["certify", "--robot", "paper_arm", "--samples", "200", "--out", str(tmp_path), "--force"]
    assert main(argv) == 0  # the paper's gains are not certified, but the report was written
    assert main([*argv, "--strict"]) == 4
    assert "not certified: exit code 4 (--strict)" in capsys.readouterr().err
    certified = [*argv, "--gains", "Lambda1=1.5,K1=85.8,L_d=1715", "--strict"]  # the designed gains
    assert main(certified) == 0


def test_quiet_silences_notes_and_progress_verbose_is_accepted(tmp_path: Path, capsys) -> None:
    argv = ["track", "--robot", "panda", "--trajectory", "sinusoid:amplitude=0.05", "--t-final", "0.2"]
    assert main([*argv, "--out", str(tmp_path / "a")]) == 0
    err = capsys.readouterr().err
    assert "note: robot 'panda': locking panda_finger_joint1, panda_finger_joint2 at 0" in err
    assert "--keep JOINT" in err and "[####" in err  # the note and a progress line
    assert main(["-q", *argv, "--out", str(tmp_path / "b")]) == 0
    assert capsys.readouterr().err == ""
    assert main([*argv, "-q", "--out", str(tmp_path / "c")]) == 0  # also after the command name
    assert capsys.readouterr().err == ""
    assert main(["-v", *argv, "--out", str(tmp_path / "d")]) == 0


def test_library_notes_go_to_the_armtrack_logger(caplog) -> None:
    with caplog.at_level(logging.INFO, logger="armtrack"):
        robot = load_robot({"example": "z1"})
    assert robot.locked == {"jointGripper": 0.0}
    (record,) = [r for r in caplog.records if "locking jointGripper" in r.getMessage()]
    assert record.name.startswith("armtrack.experiment") and record.levelno == logging.INFO
    kept = load_robot({"example": "z1", "keep": ["jointGripper"]})
    assert "jointGripper" in kept.joint_names and not kept.locked


def test_keep_names_only_usual_locks(capsys) -> None:
    argv = ["track", "--robot", "z1", "--keep", "joint1", "--trajectory", "paper1"]
    assert main(argv) == 2
    assert "not among robot 'z1''s usual locks ['jointGripper']" in capsys.readouterr().err


def test_printed_paths_are_tidy(tmp_path: Path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "examples").mkdir()
    (tmp_path / "examples" / "exp.toml").write_text(
        '[robot]\nexample = "paper_arm"\n[trajectory]\nfamily = "paper2"\n[simulation]\nt_final = 1.0\n'
        '[output]\ndir = "../armtrack-out/exp"\n'
    )
    assert main(["run", "examples/exp.toml"]) == 0
    out = capsys.readouterr().out
    assert "to armtrack-out/exp (simulation" in out and ".." not in out
    assert tidy_path(tmp_path / "a" / ".." / "b") == "b"
    assert tidy_path("/elsewhere/x/../y") == "/elsewhere/y"


def test_paper_prints_the_certificate_in_short_lines(tmp_path: Path, capsys) -> None:
    assert main(["-q", "paper", "--out", str(tmp_path), "--case", "1", "--t-final", "6"]) == 0
    out = capsys.readouterr().out
    block = out[out.index("Stability certificate") : out.index("wrote ")].splitlines()
    assert all(len(line) <= 120 for line in block)
    assert "    condition 2: fails, margin -117.2 (needs k_m ≥ 146.7, K1 = 30)" in block


def test_for_cli_replaces_each_python_remedy() -> None:
    text = "x; pass --force (overwrite=True) to replace it; or use LinearVelocityObserver(discretization='exact')"
    assert for_cli(text) == "x; pass --force to replace it; or --discretization exact"


# ---------------------------------------------------------------------- empirical outcomes
def test_horizon_from_the_rate_and_the_tail_rate_of_an_exponential() -> None:
    t = np.linspace(0.0, 4.0, 401)
    np.testing.assert_allclose(tail_rate(t, 0.7 * np.exp(-1.9 * t)), 1.9, rtol=1e-12)
    assert choose_horizon(2.0, 10.0, 1e-3) == pytest.approx(HORIZON_MARGIN * np.log(1e4) / 2.0)
    assert choose_horizon(float("nan"), 10.0, 1e-3) == 60.0
    assert choose_horizon(100.0, 10.0, 1e-3) == 3.0


def test_a_short_horizon_labels_decaying_runs_still_converging() -> None:
    robot = Robot.paper_arm()
    emp = empirical_region(robot, paper_case(1, 2), (2.0, 30.0, 30.0), distances=[3.0], samples_per_distance=2,
                           t_final=1.5, progress=False, rtol=1e-8, atol=1e-8)  # fmt: skip
    # after 1.5 s at a rate of about 2/s, ‖z1‖ from ~1 rad is still far above 1e-3 rad but decaying
    assert emp.converging.all() and not emp.converged.any() and not emp.diverged.any()
    assert np.all(emp.rate > 0.5)
    auto = empirical_region(robot, paper_case(1, 2), (2.0, 30.0, 30.0), distances=[0.1, 1.0], samples_per_distance=1,
                            progress=False, rtol=1e-8, atol=1e-8)  # fmt: skip
    assert np.isfinite(auto.horizon_rate) and auto.t_final == pytest.approx(
        choose_horizon(auto.horizon_rate, 1.0, 1e-3)
    )
    assert auto.converged.all()
