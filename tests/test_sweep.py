"""``armtrack sweep``: study files, their points, validation, executors, storage and resume.

The numbers a sweep stores are checked against independent code: axis values against numpy's
closed forms, a batched row's metrics against a plain ``simulate()`` run of the same
experiment, and the tables of two executors (and of an interrupted then resumed run) against
each other, bit for bit. Studies are tens of short paper-arm runs.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from armtrack import BacksteppingController, LinearVelocityObserver, Robot, simulate
from armtrack.cli import main
from armtrack.errors import ConfigError, OverwriteError, UnknownNameError
from armtrack.study import draw_points, load_study, read_results, run_seed, run_study, study_from_dict
from armtrack.study.axes import parse_axes
from armtrack.study.spec import validate_study
from armtrack.study.storage import TIMING_COLUMNS
from armtrack.trajectories import paper_case

SRC = Path(__file__).resolve().parents[1] / "src"

PAPER_STUDY = """\
description = "paper arm, K1 × rate"
[robot]
example = "paper_arm"
[trajectory]
family = "paper2"
[gains]
Lambda1 = 2.0
L_d = 30.0
[initial_state]
q0 = "neutral"
[simulation]
mode = "sampled"
t_final = {t_final}
settle_time = 0.5
[sweep]
chunk = {chunk}
[sweep.axes]
"gains.K1" = {{ logspace = [0, 2, 3] }}
"simulation.rate" = [100, 500]
"initial_state.v0" = ["zero", "reference"]
"""


def write_study(
    folder: Path, t_final: float = 1.0, chunk: int = 2, text: str = PAPER_STUDY, name: str = "study.toml"
) -> Path:
    path = folder / name
    path.write_text(text.format(t_final=t_final, chunk=chunk))
    return path


def results(out: Path) -> pd.DataFrame:
    return pd.read_parquet(out / "results.parquet").drop(columns=list(TIMING_COLUMNS))


# ---------------------------------------------------------------------- axes and points
def test_axis_values_match_numpy_closed_forms():
    axes = parse_axes({"a": {"linspace": [0, 1, 5]}, "b": {"logspace": [0, 3, 4]}, "c": [1, "x"]})
    np.testing.assert_array_equal(axes[0].values, [0.0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(axes[1].values, [1.0, 10.0, 100.0, 1000.0], rtol=1e-15)
    assert axes[2].values == (1, "x") and not axes[2].numeric


def test_nested_tables_are_dotted_keys():
    axes = parse_axes({"simulation": {"rate": [500, 1000]}, "gains.K1": {"values": [1]}})
    assert [a.key for a in axes] == ["simulation.rate", "gains.K1"]


def test_grid_is_the_product_first_axis_slowest():
    axes = parse_axes({"a": [1, 2], "b": [10, 20, 30]})
    points = draw_points(axes, "grid")
    assert [(p["a"], p["b"]) for p in points] == [(a, b) for a in (1, 2) for b in (10, 20, 30)]


def test_lhs_puts_one_point_in_every_stratum_of_every_axis():
    n = 40
    axes = parse_axes({"a": {"linspace": [2, 4, 2]}, "b": {"logspace": [-1, 1, 2]}})
    points = draw_points(axes, "lhs", n=n, seed=3)
    a = np.array([p["a"] for p in points])
    b = np.log10([p["b"] for p in points])
    for u in ((a - 2) / 2, (b + 1) / 2):
        assert sorted(np.floor(u * n).astype(int)) == list(range(n))


def test_random_points_are_reproducible_and_inside_the_ranges():
    axes = parse_axes({"a": {"linspace": [-1, 1, 2]}, "c": ["x", "y"]})
    p1, p2 = draw_points(axes, "random", n=50, seed=7), draw_points(axes, "random", n=50, seed=7)
    assert p1 == p2 and p1 != draw_points(axes, "random", n=50, seed=8)
    assert all(-1 <= p["a"] <= 1 and p["c"] in ("x", "y") for p in p1)


def test_run_seed_depends_on_study_seed_and_run_only():
    seeds = [run_seed(1, i) for i in range(100)]
    assert len(set(seeds)) == 100 and seeds == [run_seed(1, i) for i in range(100)]
    assert run_seed(2, 0) != run_seed(1, 0)


# ---------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("sweep", "error", "match"),
    [
        ({"axes": {"gains.K1": [1]}, "methd": "grid"}, ConfigError, r"unknown key 'methd' \(did you mean 'method'\?\)"),
        ({"axes": {}}, ConfigError, r"at least one axis"),
        ({"axes": {"gains.K1": {"logspace": [0, 3]}}}, ConfigError, r"logspace must be \[a, b, n\]"),
        ({"axes": {"gains.K1": {"linspace": [0, 3, 2.5]}}}, ConfigError, r"needs n a whole number"),
        ({"axes": {"gains.K1": {"valus": [1]}}}, ConfigError, r"unknown key 'valus' \(did you mean 'values'\?\)"),
        ({"axes": {"gains.K1": [1]}, "method": "lhs"}, ConfigError, r"method = \"lhs\" needs n"),
        ({"axes": {"gains.K1": [1]}, "method": "sobol"}, ConfigError, r"unknown 'sobol'; valid: grid, random, lhs"),
        ({"axes": {"gains.K1": [1]}, "n": 4}, ConfigError, r"n applies to method"),
    ],
)
def test_bad_sweep_tables_are_refused(sweep, error, match):
    data = {"robot": {"example": "paper_arm"}, "trajectory": {"family": "paper2"}, "sweep": sweep}
    with pytest.raises(error, match=match):
        study_from_dict(data)


@pytest.mark.parametrize(
    ("axes", "error", "match"),
    [
        ({"gains.K2": [1.0]}, ConfigError, r"axis 'gains.K2' = 1.0: .*unknown key 'K2'"),
        ({"simulation.rate": [500, 0.75]}, ConfigError, r"axis 'simulation.rate' = 0.75: .*not a whole number"),
        (
            {"robot.example": ["paper_arm", "paper_armm"]},
            UnknownNameError,
            r"axis 'robot.example' = 'paper_armm'.*did you",
        ),
        ({"gains.K1": [-1.0]}, ValueError, r"axis 'gains.K1' = -1.0"),
        ({"simulation.rate.x": [1]}, ConfigError, r"'simulation.rate' is a value"),
    ],
)
def test_bad_axis_values_are_refused_before_anything_runs(axes, error, match):
    data = {
        "robot": {"example": "paper_arm"},
        "trajectory": {"family": "paper2"},
        "simulation": {"mode": "sampled", "rate": 500.0, "t_final": 1.0},
        "sweep": {"axes": axes},
    }
    with pytest.raises(error, match=match):
        validate_study(study_from_dict(data))


def test_a_combination_that_fails_is_named_by_its_run(tmp_path):
    data = {
        "robot": {"example": "paper_arm"},
        "trajectory": {"family": "paper2"},
        "simulation": {"mode": "sampled", "rate": 500.0, "t_final": 1.0},
        # each value alone is fine, but 0.002 s is 0.6 periods at 300 Hz (1 period at 500 Hz)
        "sweep": {"axes": {"simulation.rate": [500, 300], "simulation.t_final": [1.0, 0.002]}},
    }
    with pytest.raises(
        ConfigError, match=r"run 3 \(simulation.rate = 300, simulation.t_final = 0.002\): .*whole number"
    ):
        validate_study(study_from_dict(data))


def test_missing_base_file_is_reported(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('base = "nope.toml"\n[sweep.axes]\n"gains.K1" = [1]\n')
    with pytest.raises(FileNotFoundError, match=r"base experiment file not found: .*nope.toml"):
        load_study(path)


# ---------------------------------------------------------------------- what a row holds
def test_batched_row_equals_a_plain_simulate_of_that_run(tmp_path):
    study = load_study(write_study(tmp_path))
    run_study(study, tmp_path / "out", workers=1, progress=False, log=lambda _: None)
    table = read_results(tmp_path / "out")
    robot = Robot.paper_arm()
    row = table[
        (table["gains.K1"] == 10.0) & (table["simulation.rate"] == 500.0) & (table["initial_state.v0"] == "reference")
    ]
    assert len(row) == 1 and row["status"].item() == "ok"
    traj = paper_case(2)
    res = simulate(
        robot, traj, BacksteppingController(robot, 2.0, 10.0), LinearVelocityObserver(robot, 30.0),
        t_final=1.0, mode="sampled", rate=500.0, q0=np.zeros(2), v0=traj.evaluate(0.0)[1], q_hat0=np.zeros(2),
    )  # fmt: skip
    m = res.metrics(0.5)
    assert row["rms_tracking_error"].item() == pytest.approx(m.rms_tracking_error, rel=1e-9)
    assert row["max_velocity_error"].item() == pytest.approx(m.max_velocity_error, rel=1e-9)
    for j, name in enumerate(robot.joint_names):
        assert row[f"peak_torque[{name}]"].item() == pytest.approx(np.abs(res.tau[:, j]).max(), rel=1e-9)
    assert set(table["status"]) <= {"ok", "diverged"}
    assert (table["status"] == "diverged").sum() >= 1  # K1 = 100 at 100 Hz
    assert table.loc[table["status"] == "diverged", "rms_tracking_error"].isna().all()
    assert list(table["run_id"]) == list(range(12))


# ---------------------------------------------------------------------- executors, storage, resume
@pytest.mark.slow
def test_local_and_two_dask_workers_over_tcp_give_identical_tables_with_any_workers(tmp_path):
    study = load_study(write_study(tmp_path))
    quiet = {"progress": False, "log": lambda _: None}
    run_study(study, tmp_path / "local", executor="local", workers=1, **quiet)
    run_study(study, tmp_path / "dask", executor="dask", workers=2, **quiet)
    run_study(study, tmp_path / "local2", executor="local", workers=2, **quiet)
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", protocol="tcp", dashboard_address=None) as c:
        assert c.scheduler_address.startswith("tcp://127.0.0.1:")
        run_study(study, tmp_path / "scheduler", executor="dask", scheduler=c.scheduler_address, **quiet)
    a = results(tmp_path / "local")
    for other in ("dask", "local2", "scheduler"):
        pd.testing.assert_frame_equal(a, results(tmp_path / other), check_exact=True)


def test_existing_results_are_not_replaced_and_a_changed_study_refuses_resume(tmp_path):
    path = write_study(tmp_path)
    quiet = {"progress": False, "log": lambda _: None, "workers": 1}
    run_study(load_study(path), tmp_path / "out", **quiet)
    with pytest.raises(OverwriteError, match=r"already holds a study .*pass --resume"):
        run_study(load_study(path), tmp_path / "out", **quiet)
    changed = write_study(tmp_path, t_final=2.0, name="changed.toml")
    with pytest.raises(ConfigError, match=r"--resume: the study changed since"):
        run_study(load_study(changed), tmp_path / "out", resume=True, **quiet)
    with pytest.raises(ConfigError, match=r"no study to resume"):
        run_study(load_study(changed), tmp_path / "empty", resume=True, **quiet)
    done = run_study(load_study(path), tmp_path / "out", resume=True, **quiet)
    assert done.n_skipped == 12 and done.n_done == 0


def _sweep(*args: str, **kw) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(SRC)}
    cmd = [sys.executable, "-m", "armtrack", "sweep", *args, "--no-progress"]
    return subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


@pytest.mark.slow
def test_sigint_then_resume_gives_the_uninterrupted_table(tmp_path):
    # runs long enough (~0.1 s each even on the compiled sample period) that an interrupt sent
    # when the first chunk is stored lands before the last one
    path = write_study(tmp_path, t_final=60.0, chunk=1)
    full = _sweep(str(path), "--out", str(tmp_path / "full"), "--workers", "1")
    assert full.wait(timeout=300) == 0, full.stderr.read()
    proc = _sweep(str(path), "--out", str(tmp_path / "cut"), "--workers", "1")
    parts = tmp_path / "cut" / "parts"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list(parts.glob("chunk-*.parquet")):
        time.sleep(0.01)
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=60) == 130
    stored = len(pd.read_parquet(tmp_path / "cut" / "results.parquet"))
    assert 1 <= stored < 12, f"the interrupt came too late to test anything ({stored} runs stored)"
    resumed = _sweep(str(path), "--out", str(tmp_path / "cut"), "--workers", "1", "--resume")
    _, err = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, err
    assert f"resuming: {stored} runs already stored" in err
    pd.testing.assert_frame_equal(results(tmp_path / "cut"), results(tmp_path / "full"), check_exact=True)


# ---------------------------------------------------------------------- plots
def test_heat_map_marks_every_diverged_cell(tmp_path):
    text = PAPER_STUDY.replace('"initial_state.v0" = ["zero", "reference"]\n', "")
    study = load_study(write_study(tmp_path, text=text))
    run_study(study, tmp_path / "out", workers=1, progress=False, log=lambda _: None)
    table = read_results(tmp_path / "out")
    from armtrack.study.plots import heat_map, line_plot

    ax = heat_map(table, "simulation.rate", "gains.K1", "rms_tracking_error")
    marks = [t for t in ax.texts if t.get_text() == "×"]
    assert len(marks) == (table["status"] == "diverged").sum() >= 1
    assert [t.get_text() for t in ax.get_xticklabels()] == ["100", "500"]
    with pytest.raises(UnknownNameError, match=r"--metric 'rms' is not a column.*rms_tracking_error"):
        heat_map(table, "simulation.rate", "gains.K1", "rms")
    line = line_plot(table, "gains.K1", "rms_tracking_error")
    assert len(line.get_lines()) >= 2  # one line per rate (plus the × markers)
    png = tmp_path / "map.png"
    args = ["sweep", "--plot", str(tmp_path / "out"), "--x", "simulation.rate", "--y", "gains.K1"]
    assert main([*args, "--plot-out", str(png)]) == 0 and png.stat().st_size > 10_000
    assert main([*args, "--plot-out", str(png)]) == 2  # exists: needs --force
    assert main(["sweep"]) == 2


def test_series_are_saved_per_run_with_save_series(tmp_path):
    study = load_study(write_study(tmp_path, t_final=0.6))
    run_study(study, tmp_path / "out", workers=1, save_series=True, progress=False, log=lambda _: None)
    files = sorted((tmp_path / "out" / "series").glob("run-*.parquet"))
    assert len(files) == 12
    table = read_results(tmp_path / "out")
    series = pd.read_parquet(files[0])
    row = table[table["run_id"] == 0]
    joint = Robot.paper_arm().joint_names[0]
    assert series[f"tau[{joint}]"].abs().max() == row[f"peak_torque[{joint}]"].item()


# ---------------------------------------------------------------------- empirical_region as a sweep
@pytest.mark.slow
def test_empirical_region_gives_the_same_region_in_process_and_on_workers():
    from armtrack.analysis import GainSet, empirical_region, initial_state_from_errors

    robot, traj = Robot.paper_arm(), paper_case(2)
    kw = {"distances": [0.3, 3.0], "samples_per_distance": 2, "t_final": 1.0, "mode": "sampled", "rate": 500.0}
    here = empirical_region(robot, traj, (2.0, 30.0, 30.0), progress=False, seed=4, **kw)
    there = empirical_region(robot, traj, (2.0, 30.0, 30.0), progress=False, seed=4, executor="local", workers=2, **kw)
    np.testing.assert_array_equal(here.final_error, there.final_error)
    np.testing.assert_array_equal(here.V0, there.V0)
    # each sample is the plain simulate() of the state drawn in run order from one seeded generator
    rng, gs = np.random.default_rng(4), GainSet.coerce((2.0, 30.0, 30.0), 2)
    for i, d in enumerate(kw["distances"]):
        for j in range(2):
            u = rng.normal(size=6)
            u *= d / np.linalg.norm(u)
            q0, v0, qh0 = initial_state_from_errors(robot, traj, gs, u[:2], u[2:4], u[4:])
            res = simulate(
                robot, traj, BacksteppingController(robot, 2.0, 30.0), LinearVelocityObserver(robot, 30.0),
                t_final=1.0, mode="sampled", rate=500.0, q0=q0, v0=v0, q_hat0=qh0,
            )  # fmt: skip
            # ‖z1(T)‖ as the region computes it: the row norms of the (T, nv) array (a 1-D norm
            # goes through BLAS ddot, whose fused multiply-add can differ in the last bit)
            assert here.final_error[i, j] == np.linalg.norm(res.tracking_error, axis=1)[-1]


def test_component_keys_are_axes_too(tmp_path):
    """[plant] and [model] keys swept like any other: unbatched runs, one per task."""
    text = PAPER_STUDY.split("[sweep]")[0].replace("t_final = {t_final}", "t_final = 4.0\nrate = 500.0")
    text = text.replace("settle_time = 0.5", "settle_time = 3.0") + (
        '[plant]\ntype = "pinocchio"\nfriction_velocity = 0.1\n[model]\ninertia_scale = 1.0\n'
        '[sweep]\n[sweep.axes]\n"plant.friction" = [0.0, 2.0]\n"model.inertia_scale" = [1.0, 1.3]\n'
    )
    (tmp_path / "c.toml").write_text(text.replace("{{", "{").replace("}}", "}"))
    study = load_study(tmp_path / "c.toml")
    assert [c.batched for c in study.chunks()] == [False] * 4
    run_study(study, tmp_path / "out", workers=2, progress=False, log=lambda _: None)
    table = read_results(tmp_path / "out").set_index(["plant.friction", "model.inertia_scale"])
    assert (table["status"] == "ok").all()
    # after the transient, unmodelled Coulomb friction, or a model 30 % too heavy, leaves a larger error
    rms = table["rms_tracking_error"]
    assert rms.loc[(2.0, 1.0)] > 10 * rms.loc[(0.0, 1.0)] and rms.loc[(0.0, 1.3)] > 10 * rms.loc[(0.0, 1.0)]
    # the frictionless plant with the exact model is the paper's loop: K1 = 30 from the file's defaults
    robot, traj = Robot.paper_arm(), paper_case(2)
    res = simulate(
        robot, traj, BacksteppingController(robot, 2.0, 30.0), LinearVelocityObserver(robot, 30.0),
        t_final=4.0, mode="sampled", rate=500.0, q0=np.zeros(2),
    )  # fmt: skip
    assert table.loc[(0.0, 1.0), "rms_tracking_error"] == pytest.approx(res.metrics(3.0).rms_tracking_error, rel=1e-9)


def test_the_example_study_is_the_documented_rate_by_gain_grid() -> None:
    """examples/sweep_panda_rate_gain.toml parses and validates: a full grid over the two axes."""
    study = load_study(Path(__file__).parent.parent / "examples" / "sweep_panda_rate_gain.toml")
    keys = [a.key for a in study.axes]
    assert keys == ["simulation.rate", "gains.K1"]
    assert study.method == "grid"
    sizes = [len({p[k] for p in study.points}) for k in keys]
    assert len(study.points) == sizes[0] * sizes[1]
