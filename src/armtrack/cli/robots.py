"""``armtrack robots``: the robots ``--robot NAME`` accepts — the paper's arm and every fixed-base
arm of the installed example-robot-data — with their moving joints, file and usual locks.

``--check`` loads each one as ``--robot`` does (armtrack's URDF checks, the usual locks, the
reference posture inside the limits) and reports its joints, so a robot that a newer
example-robot-data changed is seen at once.
"""

from __future__ import annotations

import argparse
import logging
import sys

from armtrack.errors import ArmtrackError

EPILOG = """\
Any other arm: give its URDF with --urdf PATH (and --package-dir DIR for package:// meshes).

examples:
  armtrack robots
  armtrack robots --check
  armtrack track --robot ur10 --trajectory sinusoid:amplitude=0.1"""


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``robots``."""
    p = subparsers.add_parser(
        "robots",
        help="list the robots --robot NAME accepts (the paper's arm and example-robot-data's arms)",
        description="List the robots armtrack knows by name: the paper's two-link arm and every fixed-base arm "
        "of the installed example-robot-data, with the joints that move, the file and the joints locked by default.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--check", action="store_true", help="also load each robot with armtrack's checks")
    p.set_defaults(run=run)


def rows(check: bool = False) -> list[tuple[str, str, str, str]]:
    """``(name, dof, file, locked)`` per robot; with ``check``, ``dof`` is the loaded model's
    ``nv`` (or ``"error: …"``)."""
    from armtrack.models import paper_arm_urdf
    from armtrack.models.examples import EXAMPLES

    out = [("paper_arm", "2", f"{paper_arm_urdf().name} (armtrack's)", "")]
    for name, entry in EXAMPLES.items():
        dof = str(entry.dof)
        if check:
            dof = _loaded_dof(name)
        out.append((name, dof, entry.urdf, ", ".join(entry.suggested_lock)))
    return out


def _loaded_dof(name: str) -> str:
    from armtrack.experiment import load_robot

    notes = logging.getLogger("armtrack.experiment")  # "locking … as this robot usually runs": the table says so
    level = notes.level
    notes.setLevel(logging.WARNING)
    try:
        robot = load_robot({"example": name})
        robot.reference_configuration()
    except ArmtrackError as exc:
        return f"error: {exc}"
    finally:
        notes.setLevel(level)
    return str(robot.nv)


def run(args: argparse.Namespace) -> int:
    """``armtrack robots``."""
    from armtrack.models.examples import package_version, robots_dir

    table = rows(args.check)
    head = ("name", "dof", f"file (in {robots_dir()})", "locked by default (--keep JOINT to move one)")
    widths = [max(len(r[i]) for r in (head, *table)) for i in range(3)]
    for r in (head, *table):
        print(f"{r[0]:<{widths[0]}}  {r[1]:>{widths[1]}}  {r[2]:<{widths[2]}}  {r[3]}".rstrip())
    print(f"\nexample-robot-data {package_version()}; any other arm: --urdf PATH")
    failed = [r[0] for r in table if r[1].startswith("error")]
    if failed:
        print(f"armtrack robots: {len(failed)} robot(s) did not load: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0
