"""URDF side of armtrack: the paper arm's closed form, the planar-arm generator, the
dynamics lint and the example-robot-data registry."""

from __future__ import annotations

from pathlib import Path

from armtrack.errors import ArmtrackFileNotFoundError
from armtrack.models.closed_form import PAPER_PARAMS, TwoLinkParams
from armtrack.models.examples import EXAMPLES
from armtrack.models.lint import lint_urdf
from armtrack.models.planar import planar_arm

PAPER_URDF_NAME = "two_link_arm.urdf"


def paper_arm_urdf() -> Path:
    """Path of the paper's two-link arm URDF.

    In an installed wheel it is shipped inside the package (``armtrack/_urdf``); in a source
    checkout it is the repository's ``urdf/`` folder.
    """
    here = Path(__file__).resolve().parent.parent
    for candidate in (here / "_urdf" / PAPER_URDF_NAME, here.parent.parent / "urdf" / PAPER_URDF_NAME):
        if candidate.is_file():
            return candidate
    raise ArmtrackFileNotFoundError(f"{PAPER_URDF_NAME} is missing from the armtrack installation; reinstall armtrack")


__all__ = ["EXAMPLES", "PAPER_PARAMS", "TwoLinkParams", "lint_urdf", "paper_arm_urdf", "planar_arm"]
