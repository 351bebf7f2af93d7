"""Provenance of a result file: which software, which robot file, which seed, which command.

Every file of results that armtrack writes (``summary.json`` of ``paper``, ``track`` and
``run``, ``certificate.json``, ``bench.json``) carries the same ``"provenance"`` entry, built
by :func:`provenance`, so a number can be traced back to the code and the model that made it::

    {"armtrack": "0.1.0", "pinocchio": "4.1.0", "numpy": "2.4.6", "scipy": "1.17.0",
     "python": "3.11.7", "platform": "Linux-…",
     "robot_file": "…/two_link_arm.urdf", "robot_file_sha256": "5f1c…",
     "seed": null, "command_line": "armtrack paper --out figs"}
"""

from __future__ import annotations

import hashlib
import platform
import shlex
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

#: the key under which the entry is stored in every result file
KEY = "provenance"
#: the command line of the ``armtrack`` command being run (set by :func:`armtrack.cli.main`)
_current_command: list[str] | None = None


def set_command_line(argv: Sequence[str] | None) -> None:
    """Record the command line of the running ``armtrack`` command (``None`` clears it)."""
    global _current_command
    _current_command = None if argv is None else list(argv)


def provenance(
    robot_file: str | Path | None = None,
    *,
    seed: int | None = None,
    argv: Sequence[str] | None = None,
) -> dict[str, Any]:
    """The provenance entry of a result file (JSON-ready).

    Args:
        robot_file: the URDF (or MJCF) the robot was loaded from; its SHA-256 is recorded.
            ``None`` when the result involves no robot file.
        seed: the seed of the run's random draws, ``None`` when it draws none.
        argv: the command line; default the running ``armtrack`` command's (see
            :func:`set_command_line`), else ``sys.argv``.
    """
    import numpy as np
    import pinocchio as pin
    import scipy

    from armtrack._version import __version__

    path = None if robot_file is None else Path(robot_file)
    return {
        "armtrack": __version__,
        "pinocchio": pin.__version__,
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "robot_file": None if path is None else str(path.resolve()),
        "robot_file_sha256": None if path is None else file_sha256(path),
        "seed": seed,
        "command_line": command_line(argv),
    }


def robot_file(robot: object) -> Path | None:
    """The file a :class:`~armtrack.robot.Robot` was loaded from (URDF or MJCF), if any."""
    return getattr(robot, "urdf_path", None) or getattr(robot, "mjcf_path", None)


def file_sha256(path: str | Path) -> str | None:
    """SHA-256 (hex) of a file's bytes; ``None`` if it cannot be read."""
    digest = hashlib.sha256()
    try:
        with Path(path).open("rb") as fh:
            for block in iter(lambda: fh.read(1 << 16), b""):
                digest.update(block)
    except OSError:
        return None
    return digest.hexdigest()


def command_line(argv: Sequence[str] | None = None) -> str:
    """The command line as a shell would re-run it (arguments quoted where needed)."""
    if argv is None:
        argv = _current_command if _current_command is not None else sys.argv
    args = list(argv)
    if args and (Path(args[0]).name in ("armtrack", "__main__.py") or args[0] == "-m"):
        args[0] = "armtrack"
    return shlex.join(args)


__all__ = ["KEY", "command_line", "file_sha256", "provenance", "robot_file", "set_command_line"]
