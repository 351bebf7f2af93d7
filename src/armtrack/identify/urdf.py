"""The identified model written back into the robot's own URDF text, and what that text says
about each moving link.

Pinocchio's body of a moving joint is the joint's child link plus every link welded to it
(fixed joints, and locked joints held where the model locks them). The identification fits
the whole body; ``identified.urdf`` must change only the moving link's own ``<inertial>``, so
the welded links are taken as the URDF says (their 10 parameters F_b, in the joint frame, are
the body's nominal parameters minus the link's own) and the link gets π_b − F_b. The
consistent fit (:mod:`armtrack.identify.consistent`) constrains exactly that link, so what is
written is a physical rigid body.

:func:`write_identified_urdf` replaces, byte for byte in place, every moving link's
``<inertial>…</inertial>`` (mass, centre of mass, inertia about it, axes of the link frame:
``rpy="0 0 0"``) and every moving joint's ``<dynamics …/>`` (``damping`` b, ``friction`` f_c;
inserted when absent). Everything else — comments, visuals, collisions, formatting — is kept.
Element positions come from expat's byte offsets, not from re-serialising the XML.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from xml.parsers import expat

import numpy as np
import pinocchio as pin

from armtrack.errors import URDFParseError
from armtrack.models.urdf_expected import rpy_matrix
from armtrack.models.urdf_source import child as child_element
from armtrack.models.urdf_source import number, vector


@dataclass(frozen=True)
class MovingLink:
    """The child link of one moving joint: its name and its own 10 parameters ``(10,)`` in the
    joint frame (Pinocchio's order m, m·c, I about the frame's origin; zeros without ``<inertial>``)."""

    joint: str
    link: str
    own: np.ndarray


def moving_links(urdf: Path, joint_names: tuple[str, ...]) -> list[MovingLink]:
    """For each moving joint of ``joint_names`` (in that order), its child link in ``urdf``.

    Raises:
        URDFParseError: a joint of ``joint_names`` is not in the file.
    """
    root = ET.parse(urdf).getroot()
    joints = {j.get("name"): j for j in root.findall("joint")}
    links = {link.get("name"): link for link in root.findall("link")}
    out = []
    for name in joint_names:
        if name not in joints:
            raise URDFParseError(f"{urdf}: no joint '{name}'; the identification's joints are {list(joint_names)}")
        child = joints[name].find("child")
        link_name = "" if child is None else child.get("link", "")
        out.append(MovingLink(name, link_name, _own_parameters(links.get(link_name), urdf)))
    return out


def _own_parameters(link: ET.Element | None, path: Path) -> np.ndarray:
    el = None if link is None else link.find("inertial")
    if link is None or el is None:
        return np.zeros(10)
    where = f"<link name='{link.get('name')}'> <inertial>"
    mass = number(child_element(el, "mass", path, where), "value", path, where)
    inertia = child_element(el, "inertia", path, where)
    i = {k: number(inertia, k, path, where, 0.0) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    tensor = np.array([[i["ixx"], i["ixy"], i["ixz"]], [i["ixy"], i["iyy"], i["iyz"]], [i["ixz"], i["iyz"], i["izz"]]])
    origin = el.find("origin")
    xyz = vector(origin, "xyz", path, where)
    rpy = vector(origin, "rpy", path, where)
    R = np.eye(3) if rpy is None else rpy_matrix(rpy)
    com = np.zeros(3) if xyz is None else xyz
    return np.array(pin.Inertia(mass, com, R @ tensor @ R.T).toDynamicParameters())


@dataclass
class _Element:
    name: str
    attrs: dict
    start: int  # byte offset of '<'
    end: int = -1  # byte offset after the closing '>'
    parent: _Element | None = None
    children: list[_Element] = field(default_factory=list)


def _elements(data: bytes) -> list[_Element]:
    """Every element with its byte span, from expat."""
    parser = expat.ParserCreate("utf-8")
    stack: list[_Element] = []
    out: list[_Element] = []

    def start(name, attrs):
        el = _Element(name, attrs, parser.CurrentByteIndex, parent=stack[-1] if stack else None, children=[])
        if stack:
            stack[-1].children.append(el)
        stack.append(el)
        out.append(el)

    def end(name):
        el = stack.pop()
        at = parser.CurrentByteIndex
        el.end = data.index(b">", at) + 1 if data[at : at + 2] == b"</" else _tag_end(data, el.start)

    parser.StartElementHandler, parser.EndElementHandler = start, end
    try:
        parser.Parse(data, True)
    except expat.ExpatError as exc:
        raise URDFParseError(f"the URDF is not well-formed XML: {exc}") from None
    return out


def _tag_end(data: bytes, start: int) -> int:
    """The offset after the '>' that closes the tag opened at ``start`` (quotes respected)."""
    quote, k = None, start
    while True:
        c = data[k : k + 1]
        if quote:
            quote = None if c == quote else quote
        elif c in (b'"', b"'"):
            quote = c
        elif c == b">":
            return k + 1
        k += 1


def _indent(data: bytes, at: int) -> str:
    line_start = data.rfind(b"\n", 0, at) + 1
    prefix = data[line_start:at]
    return prefix.decode() if prefix.strip() == b"" else ""


def _num(x: float) -> str:
    return repr(0.0 if x == 0 else float(x))


def inertial_text(params: np.ndarray, indent: str, step: str = "  ") -> str:
    """``<inertial>`` of the rigid body with 10 parameters ``params`` (mass, centre of mass,
    inertia about it in the link's axes), indented for the link's children at ``indent``."""
    body = pin.Inertia.FromDynamicParameters(np.asarray(params, dtype=float))
    c, J = body.lever, body.inertia
    inner = indent + step
    return (
        f'<inertial>\n{inner}<origin xyz="{_num(c[0])} {_num(c[1])} {_num(c[2])}" rpy="0 0 0"/>\n'
        f'{inner}<mass value="{_num(body.mass)}"/>\n'
        f'{inner}<inertia ixx="{_num(J[0, 0])}" ixy="{_num(J[0, 1])}" ixz="{_num(J[0, 2])}" '
        f'iyy="{_num(J[1, 1])}" iyz="{_num(J[1, 2])}" izz="{_num(J[2, 2])}"/>\n{indent}</inertial>'
    )


def write_identified_urdf(text: str, links: dict[str, np.ndarray], dynamics: dict[str, tuple[float, float]]) -> str:
    """``text`` with the ``<inertial>`` of each link in ``links`` (name → its own 10 parameters)
    and the ``<dynamics>`` of each joint in ``dynamics`` (name → (damping, friction)) replaced.

    Raises:
        URDFParseError: a named link or joint is not in the text.
    """
    data = text.encode("utf-8")
    elements = _elements(data)
    top = {(el.name, el.attrs.get("name")): el for el in elements if el.parent is not None and el.parent.parent is None}
    edits: list[tuple[int, int, str]] = []
    for kind, table in (("link", links), ("joint", dynamics)):
        for name, value in table.items():
            el = top.get((kind, name))
            if el is None:
                raise URDFParseError(f"the URDF has no <{kind} name='{name}'> to write the identified values into")
            edits.append(_edit(data, el, value))
    out = data
    for start, end, new in sorted(edits, reverse=True):
        out = out[:start] + new.encode("utf-8") + out[end:]
    return out.decode("utf-8")


def _edit(data: bytes, el: _Element, value) -> tuple[int, int, str]:
    """(start, end, replacement) for one link's inertial or one joint's dynamics."""
    child_name = "inertial" if el.name == "link" else "dynamics"
    child = next((c for c in el.children if c.name == child_name), None)
    if el.name == "link":
        new = lambda indent: inertial_text(value, indent)  # noqa: E731
    else:
        new = lambda indent: f'<dynamics damping="{_num(value[0])}" friction="{_num(value[1])}"/>'  # noqa: E731
    if child is not None:
        return child.start, child.end, new(_indent(data, child.start))
    if el.children:  # insert before the first child, at its indentation
        first = el.children[0]
        indent = _indent(data, first.start)
        return first.start, first.start, new(indent) + "\n" + indent
    close = data.rfind(b"</", el.start, el.end)
    if close < 0:  # <link name="x"/>: give it a body
        indent = _indent(data, el.start)
        tag_end = el.end - 2
        return tag_end, el.end, f">\n{indent}  {new(indent + '  ')}\n{indent}</{el.name}>"
    indent = _indent(data, el.start) + "  "
    return close, close, f"  {new(indent)}\n{_indent(data, el.start)}"


__all__ = ["MovingLink", "inertial_text", "moving_links", "write_identified_urdf"]
