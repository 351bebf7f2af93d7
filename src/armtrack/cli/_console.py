"""What the ``armtrack`` command shows on stderr: notes through :mod:`logging`, warnings in
one line, errors with the command line's remedy, and the documented exit codes.

The library writes its notes to the ``armtrack`` logger (a library user silences them with
``logging.getLogger("armtrack").setLevel(logging.WARNING)``); the command shows them as
``note: …`` unless ``-q``, and debug lines with ``-v``.

Error messages and warnings are written for Python users (``overwrite=True``,
``LinearVelocityObserver(discretization='exact')``, ``Robot.from_example(name)``); the
command replaces those remedies by the options that do the same (:data:`CLI_REMEDIES`).
"""

from __future__ import annotations

import logging
import os
import sys
import warnings
from collections.abc import Iterator
from contextlib import contextmanager

#: exit codes of the ``armtrack`` command
EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2
EXIT_DIVERGED = 3
EXIT_NOT_CERTIFIED = 4
EXIT_WRITE_FAILED = 5
EXIT_GROWING = 6
EXIT_RUNS_FAILED = 7
EXIT_INTERRUPTED = 130
EXIT_CODES = {
    EXIT_OK: "success (certify: the report was written, certified or not, unless --strict)",
    EXIT_INTERNAL: "an unexpected internal error (please report it, with the traceback)",
    EXIT_BAD_INPUT: "bad input: an option, file, setting or output path was refused before anything ran",
    EXIT_DIVERGED: "the simulated closed loop diverged (nothing was written)",
    EXIT_NOT_CERTIFIED: "certify --strict: the stability conditions do not hold",
    EXIT_WRITE_FAILED: "an output could not be written (e.g. a full disk); no file was left half-written",
    EXIT_GROWING: "track/run: the sampled loop was predicted unstable (ρ ≥ 1) and the run's error grows; "
    "the results were written and the verdict printed",
    EXIT_RUNS_FAILED: "sweep: some runs stopped on an error (not a divergence); the other results were written, "
    "the error messages are printed and in results.parquet's message column",
    EXIT_INTERRUPTED: "interrupted (Ctrl-C)",
}

#: Python remedies in messages and the command-line remedy that replaces each, in order
CLI_REMEDIES: tuple[tuple[str, str], ...] = (
    (" The samples computed up to then are in this error's .partial attribute.", " Nothing was written."),
    ("use Robot.from_example(name) for example-robot-data robots", "use --robot NAME for example-robot-data robots"),
    ("or use LinearVelocityObserver(discretization='exact')", "or --discretization exact"),
    ("try discretization='exact' for the observer", "try --discretization exact"),
    ("(e.g. K1 scaled by the diagonal of M(q0))", "(e.g. --gains K1=mdiag:30)"),
    ("check with the sampled-loop analysis in armtrack.analysis", "check the rate with armtrack certify --rate HZ"),
    ("--force (overwrite=True)", "--force"),
    ("--allow-unstable (allow_unstable=True)", "--allow-unstable"),
    ("pass overwrite=True to replace it", "pass --force to replace it"),
    (
        "(simulate(..., substeps=N); [simulation] substeps = N in an experiment file)",
        "(--substeps N, or [simulation] substeps = N in an experiment file)",
    ),
    ('([plant] type = "mujoco")', "(--plant mujoco)"),
    ('([plant] type = "ideal")', "(--plant ideal)"),
)

_LOGGER = "armtrack"


def for_cli(text: str) -> str:
    """``text`` with its Python remedies replaced by the command line's."""
    for python, cli in CLI_REMEDIES:
        text = text.replace(python, cli)
    return text


class _NoteFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        label = {"INFO": "note", "DEBUG": "debug"}.get(record.levelname, record.levelname.lower())
        return f"{label}: {for_cli(record.getMessage())}"


def configure_logging(verbosity: int) -> logging.Handler:
    """Show the ``armtrack`` logger on stderr: warnings only (< 0), notes (0), debug (> 0)."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_NoteFormatter())
    logger = logging.getLogger(_LOGGER)
    logger.addHandler(handler)
    logger.setLevel(logging.WARNING if verbosity < 0 else logging.INFO if verbosity == 0 else logging.DEBUG)
    logger.propagate = False
    return handler


@contextmanager
def command_output(verbosity: int) -> Iterator[None]:
    """Logging and warnings as the command shows them, for the duration of one command."""
    handler = configure_logging(verbosity)
    logger = logging.getLogger(_LOGGER)
    previous = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None) -> None:
        logger.warning("%s", for_cli(str(message)))

    warnings.showwarning = show
    try:
        yield
    finally:
        warnings.showwarning = previous
        logger.removeHandler(handler)
        logger.propagate = True
        logger.setLevel(logging.NOTSET)


def tidy_path(path: str | os.PathLike[str]) -> str:
    """A path as the command prints it: no ``..`` detours, relative to the working folder when inside it."""
    text = os.path.normpath(os.fspath(path))
    if os.path.isabs(text):
        try:
            rel = os.path.relpath(text)
        except ValueError:  # pragma: no cover - another drive on Windows
            return text
        return text if rel.startswith("..") else rel
    return text


def exit_codes_text() -> str:
    """The exit codes as lines for ``--help``."""
    return "exit codes:\n" + "\n".join(f"  {code:>3}  {meaning}" for code, meaning in EXIT_CODES.items())


__all__ = [
    "CLI_REMEDIES",
    "EXIT_BAD_INPUT",
    "EXIT_CODES",
    "EXIT_DIVERGED",
    "EXIT_GROWING",
    "EXIT_INTERNAL",
    "EXIT_INTERRUPTED",
    "EXIT_NOT_CERTIFIED",
    "EXIT_OK",
    "EXIT_WRITE_FAILED",
    "command_output",
    "configure_logging",
    "exit_codes_text",
    "for_cli",
    "tidy_path",
]
