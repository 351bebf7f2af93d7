"""``armtrack bench``: measure how fast armtrack runs its closed loops.

Prints four tables (controller cost, single run against a bare Pinocchio loop, batch
throughput, scaling with the chain length) and writes them as JSON to ``--out FILE``
(default ``armtrack-out/bench.json``). An existing file is never replaced without ``--force``.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path

from armtrack.cli._console import tidy_path
from armtrack.io import outputs, provenance

_log = logging.getLogger(__name__)

DEFAULT_OUT = Path("armtrack-out/bench.json")


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "bench",
        help="measure controller, single-run and batch speed",
        description="Time armtrack's controller, its 10 s sampled run against a hand-written Pinocchio loop "
        "and MuJoCo, the batch engine on the Panda, the matrix/RNEA forms on planar chains, the compiled "
        "sample period against its floor, continuous mode, sweep executors and the online step. A full "
        "run takes about 2.5 min on a quiet 2-core machine, --quick about 10 s; the command prints its own "
        "total at the end.",
    )
    p.add_argument("--quick", action="store_true", help="short measurements (a smoke test, < 1 min)")
    p.add_argument("--out", metavar="FILE", type=Path, default=DEFAULT_OUT, help=f"JSON output (default {DEFAULT_OUT})")
    p.add_argument("--force", action="store_true", help="replace an existing output file")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """``armtrack bench``."""
    import armtrack.bench as bench

    out: Path = args.out
    # before the measurements, so that a bad --out fails at once (links, folders, /proc, …)
    with outputs.output_file(
        out, overwrite=args.force, what="benchmark file", hint="choose another file with --out"
    ) as folder:
        results = bench.run_all(quick=args.quick, log=lambda msg: _log.info("%s", msg))
        results[provenance.KEY] = provenance.provenance()
        print(bench.format_table(results))
        folder.write_text(out.name, json.dumps(results, indent=2) + "\n")
    print(f"wrote {tidy_path(out)}", file=sys.stderr)
    return 0
