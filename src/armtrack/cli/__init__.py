"""The ``armtrack`` command line. Each sub-command lives in a module of this package that
defines ``add_parser(subparsers)`` (which registers the sub-command and its arguments) and
``run(args) -> int``."""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from armtrack.cli._console import (
    EXIT_BAD_INPUT,
    EXIT_DIVERGED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_WRITE_FAILED,
    command_output,
    exit_codes_text,
    for_cli,
)
from armtrack.errors import ArmtrackError, DivergenceError, OutputError

# sub-command name -> module in armtrack.cli
COMMANDS = {
    "paper": "paper",
    "track": "track",
    "certify": "certify",
    "bench": "bench",
    "compare": "compare",
    "sweep": "sweep",
    "drive": "drive",
    "excite": "excite",
    "identify": "identify",
    "robots": "robots",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="armtrack",
        description="Trajectory tracking of robot arms from joint positions only "
        "(backstepping controller + velocity observer).",
        epilog=exit_codes_text(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "--version", action=_Version, help="show the version and which sample period this installation runs, then exit"
    )
    _verbosity_arguments(parser, default=0)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in COMMANDS.values():
        importlib.import_module(f"armtrack.cli.{module}").add_parser(sub)
    for command in sub.choices.values():  # -q/-v also after the command name
        _verbosity_arguments(command, default=argparse.SUPPRESS)
    return parser


class _Version(argparse.Action):
    """``--version``: :func:`version_text`, computed only when asked for."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS, help=None):
        super().__init__(option_strings=option_strings, dest=dest, default=default, nargs=0, help=help)

    def __call__(self, parser, namespace, values, option_string=None):
        print(version_text())  # on stdout, as argparse's own version action prints
        parser.exit()


def version_text() -> str:
    """The version, the versions it runs on, and which sample-period implementation this
    installation offers and why (compiled, or Python only: not built, disabled, built
    against another Pinocchio)."""
    import platform

    import numpy as np
    import pinocchio as pin

    from armtrack._version import __version__
    from armtrack.simulation import native

    st = native.status()
    what = "compiled (C++)" if st["available"] == "compiled" else "Python only"
    return (
        f"armtrack {__version__} (Python {platform.python_version()}, Pinocchio {pin.__version__}, "
        f"numpy {np.__version__})\nsample period: {what}: {st['why']}"
    )


def _verbosity_arguments(parser: argparse.ArgumentParser, default: object) -> None:
    parser.add_argument(
        "-q", "--quiet", action="count", default=default, help="show only warnings and errors (no notes, no progress)"
    )
    parser.add_argument("-v", "--verbose", action="count", default=default, help="also show debug messages")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``armtrack`` console script; returns one of the documented exit codes
    (:data:`armtrack.cli._console.EXIT_CODES`)."""
    from armtrack.io import provenance

    args = build_parser().parse_args(argv)
    args.verbosity = args.verbose - args.quiet
    args.progress = args.verbosity >= 0
    provenance.set_command_line(["armtrack", *(sys.argv[1:] if argv is None else argv)])
    try:
        with command_output(args.verbosity):
            return int(args.run(args) or EXIT_OK)
    except DivergenceError as exc:
        print(f"armtrack {args.command}: error: {for_cli(str(exc))}", file=sys.stderr)
        return EXIT_DIVERGED
    except OutputError as exc:
        print(f"armtrack {args.command}: error: {for_cli(str(exc))}", file=sys.stderr)
        return EXIT_WRITE_FAILED
    except ArmtrackError as exc:
        print(f"armtrack {args.command}: error: {for_cli(str(exc))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:  # e.g. `armtrack ... | head`: the reader left, nothing to report
        sys.stderr.close()
        return EXIT_OK
    finally:
        provenance.set_command_line(None)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
