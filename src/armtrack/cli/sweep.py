"""``armtrack sweep``: run a parameter study from a file, or plot one that ran.

``armtrack sweep STUDY.toml [--out DIR] [--executor local|dask] [--workers N]
[--scheduler ADDRESS] [--resume] [--force] [--save-series]`` validates the study, prints its
size and a cost estimate, and writes ``DIR/results.parquet`` and ``DIR/study.json`` (see
:mod:`armtrack.study`). ``armtrack sweep --plot DIR --x KEY [--y KEY] [--metric NAME]``
draws the heat map (two axes) or line plot (one axis) of a finished or running study.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from armtrack.cli._console import EXIT_RUNS_FAILED
from armtrack.errors import ConfigError

_log = logging.getLogger(__name__)

DEFAULT_OUT_ROOT = Path("armtrack-out")
DEFAULT_METRIC = "rms_tracking_error"

EPILOG = """\
study file (TOML):
  base = "panda.toml"          an experiment file, and/or experiment sections inline
  [simulation]                 inline sections override the base's keys
  t_final = 5.0
  [sweep]
  method = "grid"              "grid" | "random" | "lhs" (random/lhs with n = 1000)
  seed = 1                     draws of random/lhs, and each run's seed
  chunk = 50                   runs per task (runs sharing robot, reference, rate share a batch)
  record_dt = 0.01             metrics computed on samples every record_dt (default every sample)
  [sweep.axes]                 any experiment key, by its dotted name:
  "simulation.rate" = [250, 500, 1000]
  "gains.K1" = { logspace = [0, 3, 7] }       also linspace = [a, b, n], values = [...]
  "initial_state.q0" = ["offset:0.05", "offset:0.2"]

results: DIR/results.parquet, one row per run (pandas.read_parquet): run_id, one column per
axis, seed, status (ok / diverged / error) and message, diverged_at, max_tracking_error,
rms_tracking_error, max_velocity_error, convergence_rate, peak_torque[joint], wall_time_s, chunk.

examples:
  armtrack sweep examples/sweep_panda_rate_gain.toml --out armtrack-out/rate_gain
  armtrack sweep study.toml --executor dask --workers 4
  armtrack sweep study.toml --executor dask --scheduler tcp://10.0.0.5:8786
  armtrack sweep study.toml --out DIR --resume          after a Ctrl-C or a crash
  armtrack sweep --plot armtrack-out/rate_gain --x simulation.rate --y gains.K1 --metric rms_tracking_error"""


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "sweep",
        help="run a parameter study (grid/random/LHS) on all cores or a Dask cluster",
        description="Run one experiment over a grid or sample of its keys; results in Parquet, resumable.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("study", nargs="?", type=Path, help="the study file (TOML)")
    p.add_argument("--out", metavar="DIR", type=Path, help="output folder (default armtrack-out/sweep-<study name>)")
    p.add_argument("--executor", choices=("local", "dask"), default="local", help="where the runs go (default local)")
    p.add_argument("--workers", type=int, metavar="N", help="worker processes (default: every core)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--resume", action="store_true", help="continue the study stored in --out (same study only)")
    p.add_argument("--force", action="store_true", help="replace the results stored in --out")
    p.add_argument("--save-series", action="store_true", help="also keep each run's time series (DIR/series/)")
    p.add_argument("--no-progress", action="store_true", help="no progress line")
    plot = p.add_argument_group("plotting a study's results")
    plot.add_argument("--plot", metavar="DIR", type=Path, help="plot the results in DIR instead of running")
    plot.add_argument("--x", metavar="KEY", help="axis along x (a dotted key of the study)")
    plot.add_argument("--y", metavar="KEY", help="axis along y (a heat map); omit for a line plot")
    plot.add_argument("--metric", default=DEFAULT_METRIC, help=f"column to show (default {DEFAULT_METRIC})")
    plot.add_argument("--plot-out", metavar="FILE", type=Path, help="figure file (default DIR/sweep-METRIC.png)")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """``armtrack sweep``."""
    if args.plot is not None:
        return _plot(args)
    if args.study is None:
        raise ConfigError("give a study file (armtrack sweep STUDY.toml) or --plot DIR; see armtrack sweep --help")
    from armtrack.study import load_study, run_study

    study = load_study(args.study)
    out = args.out if args.out is not None else DEFAULT_OUT_ROOT / f"sweep-{args.study.stem}"
    done = run_study(
        study, out, executor=args.executor, workers=args.workers, scheduler=args.scheduler,
        resume=args.resume, force=args.force, save_series=args.save_series, progress=not args.no_progress,
    )  # fmt: skip
    counts = ", ".join(f"{n} {s}" for s, n in sorted(done.status_counts.items())) or "nothing left to run"
    print(
        f"{done.n_done} runs in {done.wall_time_s:.1f} s ({counts}); "
        f"{done.robot_seconds:g} robot-s, {done.robot_seconds_per_second:.1f} robot-s/s"
    )
    print(f"wrote {out / 'results.parquet'} and {out / 'study.json'}")
    return _errors_reported(out, done.status_counts.get("error", 0))


def _errors_reported(out: Path, n_errors: int) -> int:
    """The exit code after a sweep: EXIT_RUNS_FAILED (and the distinct messages on stderr, at most
    three) when runs stopped on an error, which is a setup to fix, not a result like a divergence."""
    if not n_errors:
        return 0
    import pandas as pd

    rows = pd.read_parquet(out / "results.parquet", columns=["status", "message"])
    messages = rows.loc[rows["status"] == "error", "message"].drop_duplicates().tolist()
    print(f"error: {n_errors} run(s) stopped on an error; the first distinct message(s):", file=sys.stderr)
    for message in messages[:3]:
        print(f"  {message}", file=sys.stderr)
    return EXIT_RUNS_FAILED


def _plot(args: argparse.Namespace) -> int:
    from armtrack.io import outputs
    from armtrack.plotting import FORMATS, write_figure
    from armtrack.study import read_results
    from armtrack.study.plots import heat_map, line_plot

    if args.x is None:
        raise ConfigError("--plot needs --x KEY (and --y KEY for a heat map)")
    name = f"sweep-{args.metric}-{args.x}" + (f"-{args.y}" if args.y else "")
    path = args.plot_out if args.plot_out is not None else args.plot / f"{_safe(name)}.png"
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise ConfigError(f"--plot-out {path}: give a file ending in {', '.join('.' + f for f in FORMATS)}")
    # the figure's own lock: it may be drawn while the sweep still runs into that folder
    with outputs.output_file(
        path, overwrite=args.force, what="figure", hint="choose another with --plot-out"
    ) as folder:
        frame = read_results(args.plot)
        if args.y is None:
            ax = line_plot(frame, args.x, args.metric)
        else:
            ax = heat_map(frame, args.x, args.y, args.metric, boundary=_boundary(args))
        with folder.file(path.name) as fh:
            write_figure(ax.figure, fh, fmt)
    print(f"wrote {path}", file=sys.stderr)
    return 0


def _boundary(args: argparse.Namespace) -> dict | None:
    """The predicted stability boundary when one axis of the heat map is the sampling rate."""
    from armtrack.study.boundary import RATE_KEY, predicted_rates

    if RATE_KEY not in (args.x, args.y):
        return None
    other = args.y if args.x == RATE_KEY else args.x
    _log.info("predicted stability boundary: the sampled-loop check at each value of %s", other)
    return predicted_rates(args.plot, other)


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name)
