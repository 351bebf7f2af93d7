"""The robot options shared by ``track`` and ``certify``: ``--urdf | --robot``, ``--lock``,
``--package-dir``, turned into the ``[robot]`` table of an experiment file."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from armtrack.errors import ConfigError
from armtrack.experiment import ROBOT_NAMES


def add_robot_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--urdf PATH | --mjcf PATH | --robot NAME``, ``--lock JOINT[=VALUE] ...``, ``--keep JOINT ...``
    and ``--package-dir DIR``."""
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--urdf", metavar="PATH", type=Path, help="the robot's URDF file")
    source.add_argument("--mjcf", metavar="PATH", type=Path, help="the robot's MuJoCo MJCF file")
    source.add_argument(
        "--robot",
        metavar="NAME",
        help=f"a robot by name: {', '.join(ROBOT_NAMES[:6])}, … (armtrack robots lists all; their usual locks applied)",
    )
    parser.add_argument(
        "--lock",
        metavar="JOINT[=VALUE]",
        nargs="+",
        action="extend",
        default=[],
        help="hold joints fixed (at VALUE rad/m, default 0): --lock a b or --lock a --lock b",
    )
    parser.add_argument(
        "--keep",
        metavar="JOINT",
        nargs="+",
        action="extend",
        default=[],
        help="with --robot: keep these joints of the robot's usual locks moving (e.g. a gripper)",
    )
    parser.add_argument(
        "--package-dir",
        metavar="DIR",
        action="append",
        type=Path,
        default=[],
        help="folder in which package:// meshes are looked up (only the viewer needs meshes); repeatable",
    )


def robot_table(args: argparse.Namespace) -> dict[str, Any]:
    """The ``[robot]`` table of an experiment file for these options (see armtrack.experiment).

    A named robot gets its usual locks (see :func:`armtrack.experiment.load_robot`).
    """
    table: dict[str, Any] = {"lock": lock_values(args.lock)}
    if getattr(args, "keep", None):
        table["keep"] = list(args.keep)
    if args.robot is not None:
        table["example"] = args.robot
        if args.package_dir:
            raise ConfigError("--package-dir applies to --urdf; a robot given by --robot brings its own meshes")
    elif getattr(args, "mjcf", None) is not None:
        if args.package_dir:
            raise ConfigError("--package-dir applies to --urdf; an MJCF robot needs no package folders")
        table["mjcf"] = str(args.mjcf)
    else:
        table.update(urdf=str(args.urdf), package_dirs=[str(d) for d in args.package_dir])
    return table


def lock_values(items: list[str]) -> dict[str, float]:
    """``["a", "b=0.3"]`` → ``{"a": 0.0, "b": 0.3}``."""
    out: dict[str, float] = {}
    for item in items:
        name, eq, value = (s.strip() for s in item.partition("="))
        if not name:
            raise ConfigError(f"--lock {item!r}: expected JOINT or JOINT=VALUE")
        try:
            out[name] = float(value) if eq else 0.0
        except ValueError:
            raise ConfigError(f"--lock {item!r}: cannot read {value!r} as a number (rad or m)") from None
    return out
