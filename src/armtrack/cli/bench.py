"""``armtrack bench``: measure how fast armtrack runs its closed loops.

Prints four tables (controller cost, single run against a bare Pinocchio loop, batch
throughput, scaling with the chain length) and writes them as JSON to ``--out FILE``
(default ``armtrack-out/bench.json``). An existing file is never replaced without ``--force``.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from pathlib import Path

from armtrack.cli._console import tidy_path
from armtrack.errors import ConfigError, OverwriteError
from armtrack.io import provenance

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
    if out.exists() and out.is_dir():
        raise ConfigError(f"--out {out} is a folder; give a file name such as {out / 'bench.json'}")
    if out.exists() and not args.force:
        raise OverwriteError(f"{out} already exists; pass --force to replace it, or choose another file with --out")
    try:  # before the measurements, so that a bad --out fails at once
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        why = "a file is in the way" if isinstance(exc, (FileExistsError, NotADirectoryError)) else exc.strerror
        raise ConfigError(f"--out {out}: cannot create the folder {out.parent} ({why}); choose another file") from exc
    if not os.access(out.parent, os.W_OK):
        raise ConfigError(f"--out {out}: the folder {out.parent} is not writable; choose another file")
    results = bench.run_all(quick=args.quick, log=lambda msg: _log.info("%s", msg))
    results[provenance.KEY] = provenance.provenance()
    print(bench.format_table(results))
    try:
        out.write_text(json.dumps(results, indent=2) + "\n")
    except OSError as exc:
        raise ConfigError(f"--out {out}: cannot write it ({exc.strerror}); the tables above are the results") from exc
    print(f"wrote {tidy_path(out)}", file=sys.stderr)
    return 0
