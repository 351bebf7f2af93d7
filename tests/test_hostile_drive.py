"""`armtrack drive` under hostile input (issue 22, classes 3 and 6): every setting and every
output path refused before the robot moves, nothing left behind by a refusal, a loop predicted
unstable refused unless asked for, SIGTERM handled as Ctrl-C, and the log kept whatever ends
the drive (a write size limit refused before moving, a disk that fills during the drive).

The refusals before connecting use 127.0.0.77 (nothing answers there: reaching the connection
would fail differently); the others drive franky-sim on loopback and read its arm's joints to
show that it did not move."""

from __future__ import annotations

import csv
import json
import os
import re
import resource
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

import armtrack
from armtrack.cli import main
from armtrack.drive.report import DRIVE_FILES, write_experiment_toml
from armtrack.io.toml import tomllib

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "drive_fr3.toml"
ENV = {**os.environ, "PYTHONPATH": str(Path(armtrack.__file__).parents[1])}


def _experiment(tmp_path: Path, name: str, text: str | None = None, **changes) -> Path:
    """The example with some tables changed (``section={key: value}``), or ``text`` as it is."""
    path = tmp_path / f"{name}.toml"
    if text is not None:
        path.write_text(text)
        return path
    data = tomllib.loads(EXAMPLE.read_text())
    for section, values in changes.items():
        data.setdefault(section, {}).update(values)
    data["output"] = {"dir": f"out_{name}"}
    write_experiment_toml(path, data, f"test experiment {name}")
    return path


BASE = EXAMPLE.read_text()
FRICTION = "friction_feedforward = [1.137, 1.137, 1.137, 1.137, 0.763, 0.44, 0.248]"


@pytest.mark.parametrize(
    ("text", "match"),
    [
        (BASE.replace(FRICTION, "friction_feedforward = [1.0, 2.0]"),
         r"friction_feedforward has 2 values; a Franka arm has 7 joints"),
        (BASE.replace(FRICTION, "friction_feedforward = 5"),
         r"friction_feedforward must be a list of 7 numbers .*got int 5"),
        (BASE.replace(FRICTION, 'friction_feedforward = [1, 1, 1, 1, 1, 1, "x"]'),
         r"friction_feedforward\[6\] must be a friction torque in N·m \(a number\), got str 'x'"),
        (BASE.replace("friction_velocity_scale = 0.005", 'friction_velocity_scale = "fast"'),
         r"friction_velocity_scale must be a speed in rad/s \(a number\), got str 'fast'"),
        (BASE.replace("max_missed_deadlines = 5", "max_missed_deadlines = 5.5"),
         r"max_missed_deadlines must be an integer ≥ 0, got 5.5"),
        (BASE.replace("move_speed = 0.1", 'move_speed = "slow"'), r"move_speed must be a finite number, got str"),
        ("simulation = 5\n" + BASE.replace("[simulation]", "[sim]"),
         r"\[simulation\] must be a table of keys, got int 5"),
        (BASE.replace('dir = "../armtrack-out/drive_fr3"', "dir = 5"), r"\[output\] dir must be a string .*got int 5"),
        (BASE + "\n[drve]\nx = 1\n", r"unknown section \[drve\] \(did you mean 'drive'\?\)"),
        ('[robot]\nexample = "panda"\n' + BASE, r"remove \[robot\]: armtrack drive builds its model"),
    ],
)  # fmt: skip
def test_every_drive_setting_is_checked_before_connecting(tmp_path, capsys, monkeypatch, text, match):
    monkeypatch.chdir(tmp_path)
    path = _experiment(tmp_path, "bad", text)
    assert main(["drive", str(path), "--franka", "127.0.0.77", "--out", "out"]) == 2
    err = capsys.readouterr().err
    assert "bad.toml: " in err and re.search(match, err), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


@pytest.mark.parametrize("name", ["trajectory.csv", "summary.json", "drive.csv", "robot.urdf", "model"])
@pytest.mark.parametrize("force", [False, True])
def test_a_link_at_an_output_path_is_refused_before_connecting(tmp_path, capsys, name, force):
    """A dangling link is never written through, even with --force: the drive is refused before
    connecting (it used to create the file after the motion)."""
    out, target = tmp_path / "out", tmp_path / "elsewhere" / "file"
    out.mkdir()
    (out / name).symlink_to(target)
    args = ["drive", str(EXAMPLE), "--franka", "127.0.0.77", "--out", str(out)] + (["--force"] if force else [])
    assert main(args) == 2
    err = capsys.readouterr().err
    assert re.search(
        rf"{re.escape(name)} -> .*elsewhere/file: is a symbolic link; armtrack does not write through", err
    )
    assert not target.parent.exists() and sorted(p.name for p in out.iterdir()) == [name]


def test_the_reserved_space_bounds_the_log_whatever_its_numbers():
    """drive.csv written into the space reserved before the motion never outgrows it: the widest
    numbers (-1.234567891e-300, NaN, inf) on every column of 7 joints with long names."""
    from armtrack.drive.loop import DriveLog
    from armtrack.drive.report import drive_csv_bytes, drive_csv_text
    from armtrack.simulation.result import SimulationResult

    names = tuple(f"a_rather_long_joint_name_{i}" for i in range(7))
    rng = np.random.default_rng(22)
    for rows in (0, 1, 500):
        pool = np.array([-1.234567891e-300, -9.87654321e300, np.nan, -np.inf, -0.0001234567891])
        z = rng.choice(pool, size=(rows, 7))
        col = rng.choice(pool, size=rows)
        res = SimulationResult(t=col, q=z, v=z, q_hat=z, v_hat=z, q_ref=z, v_ref=z, a_ref=z, tau=z, joint_names=names)
        log = DriveLog(res, col, col, col, z, np.ones(rows, bool), None, {}, names)
        assert len(drive_csv_text(log).encode()) <= drive_csv_bytes(names, rows)


# ---------------------------------------------------------------------- with franky-sim
# slow; and on one worker, one after the other: two real-time simulators at once on a 2-core
# machine miss samples (`make test` distributes with --dist loadgroup)


def _need_franky() -> None:
    pytest.importorskip("franky")
    pytest.importorskip("franky_sim")


@pytest.fixture
def sim():
    _need_franky()
    from armtrack.drive.sim import EmbeddedSim

    with EmbeddedSim() as s:
        yield s


def _unmoved(sim, before: np.ndarray) -> None:
    """The move to the start shifts every joint by 0.1 rad; the idle arm settles by ~3e-5 rad."""
    time.sleep(0.2)
    np.testing.assert_allclose(sim.joint_positions, before, atol=1e-3)


@pytest.mark.slow
@pytest.mark.xdist_group("realtime")
@pytest.mark.parametrize(
    ("changes", "flags", "match"),
    [
        # K1 = 1e9: the sampled-loop check predicts ρ in the millions
        ({"gains": {"K1": 1e9}}, [],
         r"refused before moving: armtrack's sampled-loop check predicts the loop UNSTABLE at 1000 Hz "
         r"\(the one-period map .* spectral radius ρ = \d.*e\+0\d ≥ 1 .*pass --allow-unstable to drive it"),
        # a reference that needs 1.88 rad/s on joint 1
        ({"trajectory": {"amplitude": 0.2, "frequency": 1.5}}, [], r"refused before moving: the reference moves joint "
         r"'joint1' at 1.88.*velocity_fraction"),
    ],
)  # fmt: skip
def test_refused_before_moving_leaves_nothing_behind(tmp_path, sim, capsys, changes, flags, match):
    before = np.array(sim.joint_positions)
    exp = _experiment(tmp_path, "refused", **changes)
    assert main(["drive", str(exp), "--franka", sim.host, "--no-realtime", *flags]) == 2
    assert re.search(match, capsys.readouterr().err)
    _unmoved(sim, before)
    assert not (tmp_path / "out_refused").exists()  # not even robot.urdf (it blocked the rerun)


@pytest.mark.slow
@pytest.mark.xdist_group("realtime")
def test_library_drive_refuses_a_friction_of_the_wrong_length_before_moving(tmp_path, sim):
    from armtrack.drive import franka
    from armtrack.drive.safety import SafetyLimits
    from armtrack.errors import ConfigError
    from armtrack.experiment import experiment_from_dict

    before = np.array(sim.joint_positions)
    handle = franka.connect(sim.host, realtime=False)
    robot, _ = franka.model_from_robot(handle, tmp_path)
    tables = tomllib.loads(EXAMPLE.read_text())
    tables = {k: v for k, v in tables.items() if k not in ("drive", "output")}
    exp = experiment_from_dict({**tables, "robot": {"urdf": str(tmp_path / "robot.urdf")}})
    with pytest.raises(ConfigError, match=r"friction_feedforward needs 7 values \(one per joint\), got 2"):
        franka.drive(handle, exp, robot, SafetyLimits(), friction=franka.FrictionFeedforward((1.0, 2.0)))
    _unmoved(sim, before)


def _rows(path: Path) -> int:
    with path.open() as fh:
        return len(list(csv.reader(fh))) - 1


@pytest.mark.slow
@pytest.mark.xdist_group("realtime")
@pytest.mark.parametrize(
    ("after", "wait", "aborted"),
    [("torque control on", 1.0, "aborted: interrupted (SIGTERM)"),
     ("checks passed", 0.3, "aborted: interrupted (SIGTERM) during the move to the start")],
)  # fmt: skip
def test_sigterm_stops_the_robot_and_keeps_the_log(tmp_path, sim, after, wait, aborted):
    """SIGTERM during the torque loop or during the move to the start: the stop motion, then the
    log, then 143 (it exited 143 at once, with no stop motion and no log)."""
    exp = _experiment(
        tmp_path, "term", drive={"max_missed_deadlines": 100}, simulation={"t_final": 3.0, "settle_time": 1.5}
    )
    cmd = [sys.executable, "-m", "armtrack", "drive", str(exp), "--franka", sim.host, "--no-realtime"]
    proc = subprocess.Popen(cmd, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for line in proc.stderr:  # wait until the phase begins
            if after in line:
                break
        time.sleep(wait)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=600)  # a limit for a hang only: the stop, the files and the model run
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143, err
    out = tmp_path / "out_term"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["drive"]["aborted"] == aborted and summary["drive"]["signal"] == "SIGTERM"
    assert summary["write_errors"] == {}
    samples = summary["drive"]["samples"]
    # the lockstep clock never runs ahead of the wall clock: about 1 s of the robot's 3 s, at least one sample
    assert (1 <= samples < 3001) if after == "torque control on" else samples == 0
    assert _rows(out / "drive.csv") == samples  # every sample recorded is in the log
    q1 = np.array(sim.joint_positions)
    time.sleep(0.3)
    # the arm rests: after the torque stop within 1e-4 rad in 0.3 s; after the joint stop the
    # holding controller still settles by ~2e-4 rad (the move itself covers ~0.03 rad in 0.3 s)
    np.testing.assert_allclose(sim.joint_positions, q1, atol=1e-4 if samples else 1e-3)
    assert not [p for p in out.iterdir() if p.name.endswith(".armtrack-tmp")]


def _ignore_sigxfsz_and_limit(limit: int):
    def preexec() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit fails with EFBIG instead
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))

    return preexec


@pytest.mark.slow
@pytest.mark.xdist_group("realtime")
def test_a_write_limit_that_would_cut_the_log_is_refused_before_moving(tmp_path, sim):
    """A file size limit of 200 kB (RLIMIT_FSIZE, in the child only): the space for the log cannot
    be taken, so the drive is refused before the robot moves and leaves nothing behind."""
    before = np.array(sim.joint_positions)
    exp = _experiment(tmp_path, "limit")
    cmd = [sys.executable, "-m", "armtrack", "drive", str(exp), "--franka", sim.host, "--no-realtime"]
    proc = subprocess.run(cmd, env=ENV, capture_output=True, text=True, timeout=600,
                          preexec_fn=_ignore_sigxfsz_and_limit(200_000))  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert re.search(r"refused before moving: cannot keep \d\.\d MiB in .*out_limit for the drive's log "
                     r"\(File too large\)", proc.stderr), proc.stderr  # fmt: skip
    _unmoved(sim, before)
    assert not (tmp_path / "out_limit").exists()


FILL_DISK = textwrap.dedent(
    """
    import json, shutil, subprocess, sys
    mnt, report, exp = sys.argv[1:4]
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", mnt], check=True)
    cmd = [sys.executable, "-m", "armtrack", "drive", exp, "--franka-sim", "--out", mnt + "/out"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    lines = []
    for line in proc.stderr:
        lines.append(line)
        if "torque control on" in line:
            break
    try:  # the disk fills while the robot moves (unbuffered: nothing is left to flush at close)
        with open(mnt + "/filler", "wb", buffering=0) as fh:
            while True:
                fh.write(bytes(1 << 16))
    except OSError:
        pass
    out, err = proc.communicate(timeout=600)
    shutil.copytree(mnt + "/out", report + "/out")
    with open(report + "/result.json", "w") as fh:
        json.dump({"returncode": proc.returncode, "stdout": out, "stderr": "".join(lines) + err}, fh)
    """
)


def _namespaces_work() -> bool:
    unshare = shutil.which("unshare")
    if unshare is None or shutil.which("mount") is None:
        return False
    probe = subprocess.run([unshare, "-Urm", "true"], capture_output=True)
    return probe.returncode == 0


@pytest.mark.slow
@pytest.mark.xdist_group("realtime")
@pytest.mark.skipif(not _namespaces_work(), reason="needs unprivileged user and mount namespaces for a small tmpfs")
def test_a_disk_that_fills_during_the_drive_keeps_the_whole_log(tmp_path):
    """A 4 MB tmpfs (mounted in a user namespace: no privileges) filled while the robot moves:
    drive.csv and summary.json were reserved before the motion, so both are complete; the other
    outputs fail, are listed, and the exit code (5) says the robot moved and the outputs are
    incomplete (it was a traceback, a truncated drive.csv and no summary.json)."""
    _need_franky()
    script = tmp_path / "fill.py"
    script.write_text(FILL_DISK)
    mnt, report = tmp_path / "mnt", tmp_path / "report"
    mnt.mkdir()
    report.mkdir()
    exp = _experiment(tmp_path, "full", simulation={"t_final": 1.0, "settle_time": 0.5},
                      drive={"max_missed_deadlines": 100})  # fmt: skip
    cmd = ["unshare", "-Urm", sys.executable, str(script), str(mnt), str(report), str(exp)]
    # a limit for a hang only: franky-sim took up to 130 s to start on a busy machine
    subprocess.run(cmd, env=ENV, check=True, timeout=1200)
    result = json.loads((report / "result.json").read_text())
    assert result["returncode"] == 5, result["stderr"]
    summary = json.loads((report / "out" / "summary.json").read_text())
    samples = summary["drive"]["samples"]
    assert samples == 1001 and summary["drive"]["aborted"] is None  # the lockstep clock: every sample of 1 s
    assert _rows(report / "out" / "drive.csv") == samples
    failed = summary["write_errors"]
    assert "model/" in failed
    assert all("No space left on device" in e or "model run failed" in e for e in failed.values()), failed
    # every output is either written or listed as failed, none missing silently
    assert set(DRIVE_FILES) | {"model/"} <= set(summary["files"]) | set(failed)
    assert f"drive.csv holds all {samples} samples recorded" in result["stderr"]
    assert "the robot moved and stopped, but" in result["stderr"]
