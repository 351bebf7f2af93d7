"""`armtrack drive` end to end against franky-sim on loopback: a simulated FR3 behind the
robot's own network protocol (franky → libfranka → UDP/TCP on 127.0.0.1 → MuJoCo).

The drives run on the simulator's lockstep clock (the default of ``--franka-sim``): each 1 ms
step of the simulated arm waits for the torque of the sample before it, never faster than the
wall clock. Nothing here then depends on the machine's load: every sample of the robot's time
is computed (3 s are 3001 samples, none skipped), so the counts and the tracking bounds below
are exact properties of the experiment. The drives are kept short (they take at least their
own duration).

``test_realtime_clock_*`` (marker ``realtime``) drives franky-sim's own wall-clock loop, as a
robot would run. There a loaded machine may skip samples or end the motion (franky's 50 ms torque
watchdog), so that test asserts only what franky-sim guarantees at any load (see
:mod:`armtrack.drive.sim`): the robot's clock advances in whole 1 ms steps, every step is either
a recorded sample or a skipped one, and a drive that stops early says why.
"""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import armtrack
from armtrack.cli import main
from armtrack.drive.report import write_experiment_toml
from armtrack.io.toml import tomllib

pytest.importorskip("franky")
pytest.importorskip("franky_sim")
from armtrack.drive.sim import EmbeddedSim

# slow; and on one worker, one after the other (`make test` distributes with --dist loadgroup):
# each simulator paces itself at the wall clock, two at once only compete for the cores
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("realtime")]

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "drive_fr3.toml"
DOB_EXAMPLE = EXAMPLE.with_name("drive_fr3_dob.toml")
#: RMS ‖q − q_d‖ over t ≥ 5 s (rad) of the paper scheme alone on the nominal URDF: drive_fr3.toml
#: without its two friction lines (max_tracking_error 0.5 rad), on this clock: 0.1691 and 0.1693
#: rad in two runs (docs/drive.md, "The disturbance observer on the nominal URDF")
PAPER_NOMINAL_RMS = 0.169


def _experiment(tmp_path: Path, name: str, example: Path = EXAMPLE, **changes) -> Path:
    """The example with some tables changed (``section={key: value}``), written to tmp_path."""
    data = tomllib.loads(example.read_text())
    for section, values in changes.items():
        data.setdefault(section, {}).update(values)
    data["output"] = {"dir": f"out_{name}"}
    path = tmp_path / f"{name}.toml"
    write_experiment_toml(path, data, f"test experiment {name}")
    return path


def _rows(path: Path) -> tuple[list[str], np.ndarray]:
    with path.open() as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def _errors(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """t and per-joint q − q_d from a trajectory.csv (columns q[j], q_ref[j] of each joint)."""
    header, a = _rows(path)
    cols = [i for i, h in enumerate(header) if h.startswith("q[")]
    return a[:, 0], np.stack([a[:, i] - a[:, i + 1] for i in cols], axis=1)


def test_drive_tracks_the_example_on_the_simulated_fr3(tmp_path, capsys):
    exp = _experiment(tmp_path, "track", simulation={"t_final": 3.0, "settle_time": 1.5},
                      drive={"max_tracking_error": 0.1, "max_missed_deadlines": 100})  # fmt: skip
    scheduling = (os.sched_getscheduler(0), os.sched_getparam(0))
    assert main(["drive", str(exp), "--franka-sim"]) == 0
    # libfranka raised this thread to SCHED_FIFO 99 for its loop; the drive gives the caller its policy back
    assert (os.sched_getscheduler(0), os.sched_getparam(0)) == scheduling
    out = tmp_path / "out_track"
    summary = json.loads((out / "summary.json").read_text())
    drive = summary["drive"]
    # on the lockstep clock 3 s at 1 kHz are exactly 3001 samples, none skipped, whatever the load
    assert drive["simulator"] == {"name": "franky-sim", "clock": "lockstep"} and drive["late_samples_abort"] is False
    assert drive["aborted"] is None and drive["samples"] == 3001 and drive["skipped_samples"] == 0
    assert summary["model_check"]["mass_rel_diff"] < 1e-12 and summary["model_check"]["gravity_checked"] == 4
    # the drive and the model run are written in the same format, on the same times
    h_drive, a_drive = _rows(out / "trajectory.csv")
    h_model, a_model = _rows(out / "model" / "trajectory.csv")
    assert h_drive == h_model and a_model.shape == (301, 1 + 5 * 7) and a_drive.shape == a_model.shape
    np.testing.assert_allclose(a_drive[:, 0], a_model[:, 0], atol=1e-9)
    t, z = _errors(out / "trajectory.csv")
    _, z_model = _errors(out / "model" / "trajectory.csv")
    after = t >= 1.5
    z_drive_max = np.linalg.norm(z[after], axis=1).max()
    z_model_max = np.linalg.norm(z_model[after], axis=1).max()
    print(f"\nmax ‖q − q_d‖ for t ≥ 1.5 s: drive {z_drive_max:.3e} rad, model {z_model_max:.3e} rad")
    assert z_model_max < 1e-3
    # the simulator's unmodelled joint damping/armature leave tens of mrad on the light wrist,
    # a few on the heavy joints (friction is fed forward from the reference)
    assert z_drive_max < 0.06
    assert np.abs(z[after][:, :4]).max() < 6e-3
    assert z_drive_max > 10 * z_model_max  # the simulated robot is not the model
    assert drive["metrics"]["max_tracking_error"] == pytest.approx(z_drive_max, rel=1e-3)
    # the robot's measured q̇ is kept as a diagnostic: it matches the slope of the recorded q
    header, a = _rows(out / "trajectory.csv")
    q1, v1 = a[:, header.index("q[joint1]")], a[:, header.index("v[joint1]")]
    slope = np.gradient(q1, a[:, 0])
    assert np.abs(slope - v1)[after[: len(slope)]].max() < 0.02
    header, d = _rows(out / "drive.csv")
    # one row per sample, every period exactly one step of the robot's clock (1 ms)
    assert d.shape[0] == drive["samples"] and np.allclose(d[1:, 1], 1.0, atol=1e-6)
    assert (out / "overlay.png").stat().st_size > 10_000
    # every sample's measured q and the robot's joint torque: the log armtrack identify reads
    assert "q[joint7]" in header and "tau_J[joint1]" in header
    from armtrack.identify import read_log

    log = read_log(out / "drive.csv", tuple(f"joint{i}" for i in range(1, 8)))
    q1 = a_drive[:, h_drive.index("q[joint1]")]
    np.testing.assert_allclose(np.interp(a_drive[:, 0], log.t, log.q[:, 0]), q1, atol=1e-3)


def test_the_disturbance_observer_tracks_ten_times_better_than_the_paper_scheme(tmp_path):
    """drive_fr3_dob.toml as it is (10 s, the nominal URDF, no friction values): on the lockstep
    clock every sample is computed, so the error does not depend on the load; runs of the file
    measured 4.6724e-3, 4.6721e-3 and 4.6677e-3 rad (within 0.1 %), 36× below the goal's bound."""
    exp = _experiment(tmp_path, "dob", DOB_EXAMPLE)
    assert main(["drive", str(exp), "--franka-sim"]) == 0
    out = tmp_path / "out_dob"
    drive = json.loads((out / "summary.json").read_text())["drive"]
    assert drive["aborted"] is None and drive["samples"] == 10001 and drive["skipped_samples"] == 0
    t, z = _errors(out / "trajectory.csv")
    after = t >= 5.0
    rms = float(np.sqrt(np.mean(np.sum(z[after] ** 2, axis=1))))  # trajectory.csv: every 10th sample
    assert drive["metrics"]["rms_tracking_error"] == pytest.approx(rms, rel=0.01)
    print(f"\nRMS ‖q − q_d‖ over t ≥ 5 s: {rms:.4e} rad ({PAPER_NOMINAL_RMS / rms:.1f}× better than the paper scheme)")
    assert rms <= 0.1 * PAPER_NOMINAL_RMS
    # within the drive's default abort threshold over the whole run, start transient included
    assert np.linalg.norm(z, axis=1).max() < 0.05


def test_drive_with_an_identified_model(tmp_path):
    """--model DIR: the controller runs on the identification's URDF with its rotor inertia and
    feeds its friction forward; the robot's own URDF is still the one checked against the robot."""
    import pinocchio as pin

    from armtrack import Robot
    from armtrack.identify import IdentifySettings, ModelTerms, MotionLog, identify
    from armtrack.identify import report as id_report
    from armtrack.trajectories import FourierSeries

    first = _experiment(tmp_path, "first", simulation={"t_final": 1.0, "settle_time": 0.5},
                        drive={"max_tracking_error": 0.1, "max_missed_deadlines": 100})  # fmt: skip
    assert main(["drive", str(first), "--franka-sim"]) == 0
    robot = Robot.from_urdf(tmp_path / "out_first" / "robot.urdf")
    truth = robot.model.copy()
    truth.armature = np.full(7, 0.1)
    rng = np.random.default_rng(0)
    k = np.arange(1, 4)
    a, b = 0.2 * rng.standard_normal((7, 3)) / k, 0.2 * rng.standard_normal((7, 3)) / k
    a[:, -1], b[:, -1] = -(a[:, :-1] @ k[:-1]) / 3, -(b[:, :-1] @ k[:-1] ** 2) / 9
    traj = FourierSeries(np.array([0, 0, 0, -1.57, 0, 1.57, 0.785]), a, b, 0.2, periods=2)
    t = np.arange(0.0, traj.duration, 0.02)
    q, v, acc = traj.evaluate_many(t)
    data = truth.createData()
    tau = np.stack([pin.rnea(truth, data, *s) for s in zip(q, v, acc, strict=True)]) + 0.2 * v
    tau += 0.5 * np.tanh(v / 0.01)
    result = identify([MotionLog(t, q, tau, robot.joint_names, v=v, a=acc)], robot,
                      IdentifySettings(terms=ModelTerms(friction_velocity=0.01), derivatives="given"))  # fmt: skip
    id_report.write(result, tmp_path / "identified", figures=False)
    second = _experiment(tmp_path, "second", simulation={"t_final": 1.0, "settle_time": 0.5},
                         drive={"max_tracking_error": 0.1, "max_missed_deadlines": 100})  # fmt: skip
    model = ["--model", str(tmp_path / "identified")]
    assert main(["drive", str(second), "--franka-sim", *model]) == 2  # with its [drive] friction_feedforward: refused
    data = tomllib.loads(second.read_text())
    for key in ("friction_feedforward", "friction_velocity_scale"):
        data["drive"].pop(key)
    write_experiment_toml(second, data, "test experiment second", overwrite=True)
    assert main(["drive", str(second), "--franka-sim", *model]) == 0
    drive = json.loads((tmp_path / "out_second" / "summary.json").read_text())["drive"]
    assert drive["aborted"] is None
    assert np.allclose(drive["armature"], 0.1, rtol=1e-3)  # joint 1's sits partly in link 1's I_zz
    assert np.allclose(drive["friction_feedforward"]["damping"], 0.2, rtol=1e-6)


def test_bad_gain_aborts_and_keeps_the_log(tmp_path, capsys):
    exp = _experiment(tmp_path, "bad", gains={"K1": "mdiag:300"}, simulation={"t_final": 3.0, "settle_time": 1.5},
                      drive={"max_saturation_time": 2.0})  # fmt: skip
    assert main(["-q", "drive", str(exp), "--franka-sim", "--allow-unstable"]) == 1
    err = capsys.readouterr().err
    assert "sampled loop ρ = 1.187 (UNSTABLE, driven as --allow-unstable asks)" in err
    out = tmp_path / "out_bad"
    drive = json.loads((out / "summary.json").read_text())["drive"]
    assert "tracking error" in drive["aborted"] and "above max_tracking_error = 0.05" in drive["aborted"]
    # the reason is printed on stderr, -q included, as the last line
    assert err.rstrip().splitlines()[-1] == f"armtrack drive: {drive['aborted']}"
    t, z = _errors(out / "trajectory.csv")
    assert 0.02 < t[-1] < 1.0  # aborted early, the samples up to then kept
    norm = np.linalg.norm(z, axis=1)
    assert norm.max() < 0.08  # stopped near the threshold, not after a runaway
    assert drive["samples"] < 1000


@pytest.mark.realtime
def test_realtime_clock_keeps_what_franky_sim_guarantees(tmp_path, capsys):
    """franky-sim's own wall-clock loop, as a robot runs: how many samples a loaded machine skips,
    and whether franky's 50 ms torque watchdog ends the motion, depend on the load; these do not."""
    exp = _experiment(tmp_path, "rt", simulation={"t_final": 2.0, "settle_time": 1.0})
    code = main(["-q", "drive", str(exp), "--franka-sim", "--sim-clock", "realtime"])
    err = capsys.readouterr().err
    out = tmp_path / "out_rt"
    drive = json.loads((out / "summary.json").read_text())["drive"]
    assert drive["simulator"] == {"name": "franky-sim", "clock": "realtime"} and drive["late_samples_abort"] is True
    if drive["aborted"] is None:  # done: the whole reference, up to t_final
        assert code == 0 and drive["samples"] >= 1 and "aborted" not in err
    else:  # stopped early (e.g. the watchdog on a loaded machine): exit 1, the reason on stderr, the log kept
        assert code == 1 and err.rstrip().splitlines()[-1] == f"armtrack drive: {drive['aborted']}"
    if drive["samples"] == 0:
        return
    _, d = _rows(out / "drive.csv")
    steps = d[:, 0] / 1e-3
    # the robot's clock advances in whole 1 ms physics steps, from 0 at the first torque sample
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-6)
    assert steps[0] == 0 and np.all(np.diff(np.round(steps)) >= 1) and len(steps) == drive["samples"]
    # each sample's period is the robot's time since the previous one; the steps between two
    # recorded samples are the skipped ones (the count also covers a gap past t_final)
    np.testing.assert_allclose(d[1:, 1], np.diff(steps), atol=1e-6)
    assert np.sum(np.diff(np.round(steps)) - 1) <= drive["skipped_samples"]
    if drive["aborted"] is None:
        assert steps[-1] == pytest.approx(2000.0, abs=1e-6) or drive["skipped_samples"] > 0


@pytest.fixture
def sim():
    with EmbeddedSim() as s:
        yield s


def test_refuses_a_reference_outside_the_limits_before_moving(tmp_path, sim, capsys):
    before = np.array(sim.joint_positions)
    exp = _experiment(tmp_path, "fast", trajectory={"amplitude": 0.2, "frequency": 1.5})  # 1.88 rad/s
    assert main(["drive", str(exp), "--franka", sim.host, "--no-realtime"]) == 2
    err = capsys.readouterr().err
    assert "refused before moving" in err and "joint 'joint1' at 1.88" in err and "velocity_fraction" in err
    time.sleep(0.2)
    # the move to the start would have shifted every joint by 0.1 rad; the idle arm's holding
    # controller lets it settle by ~3e-5 rad while a client connects
    np.testing.assert_allclose(sim.joint_positions, before, atol=1e-3)
    assert not (tmp_path / "out_fast" / "trajectory.csv").exists()


def test_dry_run_checks_without_moving(tmp_path, sim, capsys):
    before = np.array(sim.joint_positions)
    exp = _experiment(tmp_path, "dry")
    assert main(["drive", str(exp), "--franka", sim.host, "--no-realtime", "--dry-run"]) == 0
    captured = capsys.readouterr()
    assert "all checks passed, nothing moved" in captured.out and "M(q) agrees to" in captured.err
    np.testing.assert_allclose(sim.joint_positions, before, atol=1e-3)  # as above: 0.1 rad if it had moved
    assert not (tmp_path / "out_dry").exists()


def test_ctrl_c_stops_the_robot(tmp_path, sim):
    exp = _experiment(tmp_path, "sigint", drive={"max_missed_deadlines": 100})
    env = {**os.environ, "PYTHONPATH": str(Path(armtrack.__file__).parents[1])}
    cmd = [sys.executable, "-m", "armtrack", "drive", str(exp), "--franka", sim.host, "--no-realtime"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        for line in proc.stderr:  # wait until the torque loop runs
            if "torque control on" in line:
                break
        time.sleep(1.0)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=600)  # a limit for a hang only: the stop, the files and the model run
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    assert "armtrack drive: aborted: interrupted (Ctrl-C)" in err
    summary = json.loads((tmp_path / "out_sigint" / "summary.json").read_text())
    assert summary["drive"]["aborted"] == "aborted: interrupted (Ctrl-C)"
    # stopped after at most about 1 s of the robot's time (its clock never runs ahead of the wall
    # clock), long before the 10 s of the experiment; at least one sample ran
    assert 1 <= summary["drive"]["samples"] < 9000
    # after the graceful stop the arm rests: two readings 0.3 s apart agree
    q1 = np.array(sim.joint_positions)
    time.sleep(0.3)
    np.testing.assert_allclose(sim.joint_positions, q1, atol=1e-4)


def test_the_embedded_simulator_listens_on_loopback_only(sim):
    """Every socket of the server process, with a client connected (its UDP state socket
    exists only then), is bound to a loopback address."""
    import franky

    psutil = pytest.importorskip("psutil")
    robot = franky.Robot(sim.host, realtime_config=franky.RealtimeConfig.Ignore)
    assert len(np.asarray(robot.state.q)) == 7  # state arrives over UDP
    proc = psutil.Process(sim.pid)
    conns = proc.net_connections(kind="inet") if hasattr(proc, "net_connections") else proc.connections(kind="inet")
    bound = {(c.type, c.laddr.ip, c.laddr.port) for c in conns if c.laddr}
    import socket

    assert (socket.SOCK_STREAM, sim.host, 1337) in bound  # the robot's command port
    assert any(kind == socket.SOCK_DGRAM for kind, _, _ in bound)  # the state socket
    assert sim.host.startswith("127.")
    assert all(ip.startswith("127.") for _, ip, _ in bound), bound
    del robot
