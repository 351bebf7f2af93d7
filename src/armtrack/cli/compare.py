"""``armtrack compare [FILE.toml] [--robot …] [--schemes …] [--scenarios …] [--out DIR]``: the
paper's scheme against the position-only alternatives, on ideal and realistic loops.

Writes ``comparison.csv``, ``comparison.json``, ``comparison.md``, ``traces.json``, ``errors_<robot>.png`` and
``rms_map.png`` into ``--out`` (default ``armtrack-out/compare``); files there are replaced
only with ``--force``. Flags override the file's ``[compare]`` table.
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
    p.add_argument("--workers", type=int, metavar="N", help="processes (default: all cores)")
    p.add_argument("--out", type=Path, metavar="DIR", help=f"output folder (default {DEFAULT_OUT})")
    p.add_argument("--force", action="store_true", help="replace earlier comparison files in --out")
    p.add_argument("--format", choices=FORMATS, default="png", help="file format of the figures (png)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(run=run)


def _study(args: argparse.Namespace):
    from armtrack._validation import did_you_mean
    from armtrack.compare import Study, load_scenarios, resolve_scenarios, resolve_schemes
    from armtrack.compare.config import load_study
    from armtrack.compare.robots import CASES
    from armtrack.errors import UnknownNameError

    study, out = (Study(), None) if args.file is None else load_study(args.file)
    changes: dict = {}
    if args.robot:
        for r in args.robot:
            if r not in CASES:
                raise UnknownNameError(
                    f"unknown robot '{r}'{did_you_mean(r, CASES)}; compare knows: {', '.join(CASES)}"
                )
        changes["robots"] = tuple(args.robot)
    if args.schemes:
        changes["schemes"] = tuple(s.name for s in resolve_schemes(args.schemes))
    if args.scenarios:
        own = load_scenarios(args.file) if args.file is not None and _has_scenarios(args.file) else {}
        changes["scenarios"] = tuple(resolve_scenarios(args.scenarios, own))
    if args.workers is not None:
        if args.workers < 1:
            raise ConfigError(f"--workers must be ≥ 1, got {args.workers}")
        changes["workers"] = args.workers
    return dataclasses.replace(study, **changes), args.out or out or DEFAULT_OUT


def _has_scenarios(path: Path) -> bool:
    from armtrack.io.toml import read_toml

    return "scenarios" in read_toml(path, "compare file")


def run(args: argparse.Namespace) -> int:
    """``armtrack compare``."""
    from armtrack.compare import report
    from armtrack.io import outputs
    from armtrack.simulation.executors import worker_count

    study, out = _study(args)
    out = Path(out)
    figures = ["rms_map", *(f"errors_{r}" for r in study.robots)]
    names = [*report.FILES, *(figure_name(stem, args.format) for stem in figures)]
    n_cells = len(study.robots) * len(study.schemes) * len(study.scenarios)
    # never more processes than runs of the first phase, nor than the memory holds
    workers = worker_count(study.workers, tasks=_first_phase_runs(study), what="--workers")
    study = dataclasses.replace(study, workers=workers)
    with outputs.output_folder(out, files=names, overwrite=args.force) as folder:
        size = f"{len(study.robots)} robot(s) × {len(study.schemes)} schemes × {len(study.scenarios)} scenarios"
        print(f"armtrack compare: {size} = {n_cells} cells, on {workers} process(es)", file=sys.stderr)
        paths, elapsed = _compare(study, folder, args)
    print((out / "comparison.md").read_text())
    print(f"{n_cells} cells in {elapsed:.1f} s on {workers} process(es); wrote "
          + ", ".join(str(p) for p in paths), file=sys.stderr)  # fmt: skip
    return 0


def _first_phase_runs(study) -> int:
    from armtrack.compare.schemes import SCHEMES

    per_cell = sum(1 + (len(study.grid) if SCHEMES[name].tunable else 0) for name in study.schemes)
    return len(study.robots) * len(study.scenarios) * per_cell


def _compare(study, folder, args: argparse.Namespace) -> tuple[list[Path], float]:
    """Run the study and write its files together (a killed run leaves none of them)."""
    from armtrack.compare import report, run_study
    from armtrack.compare.figures import write_figures
    from armtrack.io.progress import ProgressLine

    progress = None if args.no_progress else ProgressLine("compare")
    t0 = time.perf_counter()
    rows = run_study(study, progress=progress)
    elapsed = time.perf_counter() - t0
    meta = {
        **study.meta,
        "robots": list(study.robots),
        "schemes": list(study.schemes),
        "scenarios": [s.to_dict() for s in study.scenarios],
        "same_bandwidth": study.same_bandwidth,
        "grid": list(study.grid),
        "workers": study.workers,
        "elapsed_s": round(elapsed, 1),
        provenance.KEY: provenance.provenance(seed=study.meta.get("seed")),
    }
    with folder.transaction():
        paths = report.write_all(rows, meta, folder) + write_figures(rows, folder, args.format)
    return paths, elapsed
