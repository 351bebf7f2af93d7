"""``armtrack compare [FILE.toml] [--robot …] [--schemes …] [--scenarios …] [--plant SPEC]
[--executor local|dask] [--workers N] [--scheduler ADDRESS] [--out DIR]``: the paper's scheme
against the position-only alternatives, on ideal and realistic loops.

Writes ``comparison.csv``, ``comparison.json``, ``comparison.md``, ``traces.json``, ``errors_<robot>.png`` and
``rms_map.png`` into ``--out`` (default ``armtrack-out/compare``); files there are replaced
only with ``--force`` (:mod:`armtrack.io.outputs`). Flags override the file's ``[compare]`` table.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

from armtrack.errors import ConfigError
from armtrack.io import provenance
from armtrack.plotting import FORMATS, figure_name

DEFAULT_OUT = Path("armtrack-out/compare")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    from armtrack.compare import CASES, PRESETS, SCHEMES

    p = subparsers.add_parser(
        "compare",
        help="compare velocity sources and controllers on ideal and realistic loops",
        description="Run every scheme (controller + velocity source) on every scenario for each robot, at the "
        "same observer bandwidth and tuned on a separate reference, and write the table, a verdict and figures.",
    )
    p.add_argument("file", nargs="?", type=Path, help="a compare file (TOML); see armtrack.compare.config")
    p.add_argument("--robot", nargs="+", metavar="NAME", help=f"robots ({', '.join(CASES)}; default both)")
    p.add_argument("--schemes", nargs="+", metavar="NAME", help=f"schemes (default all: {', '.join(SCHEMES)})")
    p.add_argument("--scenarios", nargs="+", metavar="NAME", help=f"scenarios (default all: {', '.join(PRESETS)})")
    p.add_argument("--plant", metavar="SPEC", help="the plant of every scenario, TYPE[:key=value,...] (e.g. mujoco)")
    p.add_argument("--executor", choices=("local", "dask"), help="where the runs go (default local)")
    p.add_argument("--workers", type=int, metavar="N", help="processes (default: all cores; 1: this process)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--out", type=Path, metavar="DIR", help=f"output folder (default {DEFAULT_OUT})")
    p.add_argument("--force", action="store_true", help="replace earlier comparison files in --out")
    p.add_argument("--format", choices=FORMATS, default="png", help="file format of the figures (png)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


def _comparison(args: argparse.Namespace):
    from armtrack.cli._component_args import plant_table
    from armtrack.compare import Comparison, resolve_scenarios, resolve_schemes
    from armtrack.compare.comparison import robot_case_name
    from armtrack.compare.config import load_comparison, read_file
    from armtrack.compare.scenarios import scenario_from_table
    from armtrack.compare.schemes import scheme_from_table

    comparison, out = (Comparison(), None) if args.file is None else load_comparison(args.file)
    data = {} if args.file is None else read_file(args.file)
    changes: dict = {}
    if args.robot:
        changes["robots"] = tuple(robot_case_name(r) for r in args.robot)
    if args.schemes:
        own = {n: scheme_from_table(n, t) for n, t in data.get("schemes", {}).items()}
        changes["schemes"] = tuple(resolve_schemes(args.schemes, own))
    if args.scenarios:
        own = {n: scenario_from_table(n, t) for n, t in data.get("scenarios", {}).items()}
        changes["scenarios"] = tuple(resolve_scenarios(args.scenarios, own))
    if args.plant is not None:
        changes["plant"] = plant_table(args.plant)
    if args.workers is not None:
        if args.workers < 1:
            raise ConfigError(f"--workers must be ≥ 1, got {args.workers}")
        changes["workers"] = args.workers
    for key in ("executor", "scheduler"):
        if getattr(args, key) is not None:
            changes[key] = getattr(args, key)
    if args.scheduler is not None and args.workers is None:
        changes["workers"] = None
    return dataclasses.replace(comparison, **changes), args.out or out or DEFAULT_OUT


def run(args: argparse.Namespace) -> int:
    """``armtrack compare``."""
    from armtrack.compare import report
    from armtrack.io import outputs
    from armtrack.simulation.executors import available_cores, worker_count

    c, out = _comparison(args)
    out = Path(out)
    figures = ["rms_map", *(f"errors_{r}" for r in c.robots)]
    names = [*report.FILES, *(figure_name(stem, args.format) for stem in figures)]
    n_cells = len(c.robots) * len(c.schemes) * len(c.scenarios)
    if c.scheduler is None:  # never more processes than runs of the first phase, nor than the memory holds
        c = dataclasses.replace(c, workers=worker_count(c.workers, tasks=_first_phase_runs(c), what="--workers"))
    where = _where(c, available_cores())
    with outputs.output_folder(out, files=names, overwrite=args.force) as folder:
        print(f"armtrack compare: {len(c.robots)} robot(s) × {len(c.schemes)} schemes × "
              f"{len(c.scenarios)} scenarios = {n_cells} cells, on {where}", file=sys.stderr)  # fmt: skip
        paths, elapsed = _compare(c, folder, args)
    print((out / "comparison.md").read_text())
    print(f"{n_cells} cells in {elapsed:.1f} s on {where}; wrote " + ", ".join(str(p) for p in paths),
          file=sys.stderr)  # fmt: skip
    return 0


def _first_phase_runs(c) -> int:
    per_cell = sum(1 + (len(c.grid) if scheme.tunable else 0) for scheme in c.schemes)
    return len(c.robots) * len(c.scenarios) * per_cell


def _compare(c, folder, args: argparse.Namespace) -> tuple[list[Path], float]:
    """Run the comparison and write its files together (a killed run leaves none of them)."""
    from armtrack.compare import report, run_comparison
    from armtrack.compare.figures import write_figures
    from armtrack.io.progress import ProgressLine

    progress = None if args.no_progress else ProgressLine("compare")
    t0 = time.perf_counter()
    rows = run_comparison(c, progress=progress)
    elapsed = time.perf_counter() - t0
    meta = {
        **c.meta,
        **c.describe(),
        "workers": c.workers,
        "elapsed_s": round(elapsed, 1),
        provenance.KEY: provenance.provenance(seed=c.meta.get("seed")),
    }
    with folder.transaction():
        paths = report.write_all(rows, meta, folder) + write_figures(rows, folder, args.format)
    return paths, elapsed


def _where(c, cores: int) -> str:
    """Where the runs go, in words."""
    if c.executor == "dask":
        return f"the Dask cluster at {c.scheduler}" if c.scheduler else f"a local Dask cluster of {c.workers or cores}"
    return "this process" if c.workers == 1 else f"{c.workers or cores} process(es)"
