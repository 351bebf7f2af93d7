"""Reading an MJCF file's text before any XML parser sees it, as :mod:`~armtrack.models.urdf_source`
does for a URDF.

Two of Pinocchio's behaviours make the limits necessary (Pinocchio 4.1, measured):

- its MJCF parser (boost's property tree) recurses once per nested element: 10 000 nested
  elements overflow the stack and kill the process (SIGSEGV; 5 000 still load). MuJoCo's own
  reader stops at about 500 levels. armtrack refuses more than :data:`MAX_MJCF_DEPTH` levels,
  counted on the text by a regular expression, before the standard library, Pinocchio or
  MuJoCo parse it;
- it builds one ``pin.Data`` of the model while it reads (to place the joints at the reference
  configuration), about 30 nv³ bytes: 0.9 GB for a chain of 300 bodies, 3.8 GB for 500. The
  joints in ``<worldbody>`` are counted on the text (:attr:`MjcfSource.joint_count`) so that
  :func:`~armtrack.models.capacity.check_model_fits` can refuse such a chain before that
  memory is taken.

A file above :data:`MAX_MJCF_BYTES` is refused from its size alone; the text must be UTF-8
(a byte-order mark is accepted) without a ``<!DOCTYPE>`` (expat would expand its entities,
Pinocchio's and MuJoCo's readers do not). The text returned is the one Pinocchio is given, so
the checks and the model see the same bytes.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

from armtrack.errors import ArmtrackFileNotFoundError, URDFParseError
from armtrack.models.capacity import check_model_fits
from armtrack.models.urdf_source import refuse_dtd

#: largest MJCF file read, bytes (an arm's MJCF is a few kB to a few hundred kB; meshes are files of their own)
MAX_MJCF_BYTES = 8 * 2**20
#: deepest nesting of elements accepted (a chain of ~245 bodies; Pinocchio's parser crashes near 10 000)
MAX_MJCF_DEPTH = 250

_TOO_LARGE = (
    "Pinocchio's MJCF parser builds that workspace for the whole file before any joint can be locked: "
    "remove bodies from the file (a fixed-base arm has a few dozen joints)"
)
#: comments, CDATA sections and processing instructions: no elements inside
_HIDDEN = re.compile(r"<!--.*?-->|<!\[CDATA\[.*?\]\]>|<\?.*?\?>", re.S)
#: one tag: closing slash, name, the rest up to '>' (attribute values may not hold '<' in XML)
_TAG = re.compile(r"<(/?)([A-Za-z_][\w:.-]*)[^<>]*?(/?)>")


@dataclass(frozen=True)
class MjcfSource:
    """An MJCF file's text and its parsed tree (``root`` is ``<mujoco>``); ``joint_count`` is the
    number of ``<joint>`` and ``<freejoint>`` elements inside ``<worldbody>``."""

    path: Path
    text: str
    root: ET.Element
    joint_count: int


def scan_elements(text: str, limit: int = MAX_MJCF_DEPTH) -> tuple[int, int, int]:
    """``(depth, line, joints)`` of the XML ``text`` without parsing it: the deepest nesting of
    elements and the line where it is first reached (the scan stops once it passes ``limit``),
    and the number of ``<joint>``/``<freejoint>`` tags inside ``<worldbody>``."""
    visible = _HIDDEN.sub(lambda m: " " * len(m.group(0)), text)
    depth = deepest = joints = 0
    at, world = 0, -1  # world: the depth of an open <worldbody>, or -1
    for tag in _TAG.finditer(visible):
        closing, name, empty = tag.group(1), tag.group(2), tag.group(3)
        if closing:
            depth -= 1
            if depth == world:
                world = -1
            continue
        if world >= 0 and name in ("joint", "freejoint"):
            joints += 1
        if empty:
            continue
        if name == "worldbody" and world < 0:
            world = depth
        depth += 1
        if depth > deepest:
            deepest, at = depth, tag.start()
            if deepest > limit:
                break
    return deepest, text.count("\n", 0, at) + 1, joints


def read_mjcf_source(path: str | Path) -> MjcfSource:
    """Read and parse an MJCF file, refusing what could crash or exhaust a parser (module docstring).

    Raises:
        ArmtrackFileNotFoundError: ``path`` is not an existing regular file.
        URDFParseError: too large, not UTF-8, a DTD, nested too deeply, not well-formed XML, no
            ``<mujoco>`` root or no ``<worldbody>``.
        UnsupportedRobotError: so many joints that the parser's ``pin.Data`` would not fit in memory.
    """
    path = Path(path).expanduser()
    if not path.is_file():
        raise ArmtrackFileNotFoundError(
            f"MJCF file not found: {path} (resolved to {path.resolve()}); check the path"
            ' (CLI: --mjcf PATH; experiment file: [robot] mjcf = "PATH", relative to the file)'
        )
    size = path.stat().st_size
    if size > MAX_MJCF_BYTES:
        raise URDFParseError(
            f"{path} is {size / 2**20:.1f} MiB; an MJCF file above {MAX_MJCF_BYTES / 2**20:g} MiB is refused "
            "unread (an arm's MJCF is a few hundred kB at most; meshes belong in files of their own)"
        )
    data = path.read_bytes()
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise URDFParseError(
            f"{path} is not UTF-8 text (byte {exc.start} is {data[exc.start : exc.start + 1]!r}); "
            "Pinocchio's and MuJoCo's readers read UTF-8 only: save the file as UTF-8"
        ) from None
    depth, line, joints = scan_elements(text)
    if depth > MAX_MJCF_DEPTH:
        raise URDFParseError(
            f"{path}: elements nested more than {MAX_MJCF_DEPTH} levels deep (line {line}); Pinocchio's MJCF "
            "parser recurses once per level and crashes on deep files (MuJoCo refuses beyond about 500). "
            "A fixed-base arm is a chain of a few dozen bodies: flatten the file"
        )
    # Pinocchio's parser builds a pin.Data of the whole model (locked joints included) while it reads
    check_model_fits(joints, f"MJCF file {path.name} ({joints} joints)", remedy=_TOO_LARGE)
    refuse_dtd(path, text)
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        line, col = exc.position
        raise URDFParseError(
            f"{path} is not well-formed XML (line {line}, column {col}): {exc}; fix the file"
        ) from None
    if root.tag != "mujoco":
        hint = " (this looks like a URDF: use --urdf / Robot.from_urdf)" if root.tag == "robot" else ""
        raise URDFParseError(f"{path}: the root element is <{root.tag}>, an MJCF file needs <mujoco>{hint}")
    if root.find("worldbody") is None:
        raise URDFParseError(f"{path}: no <worldbody>; an MJCF robot is a tree of <body> elements in <worldbody>")
    return MjcfSource(path=path, text=text, root=root, joint_count=joints)


__all__ = ["MAX_MJCF_BYTES", "MAX_MJCF_DEPTH", "MjcfSource", "read_mjcf_source", "scan_elements"]
