"""The numbers of an MJCF file as MuJoCo means them, read without Pinocchio.

Pinocchio reads a vector attribute with a C++ stream into an uninitialised array: a value it
cannot read (``nan``, ``inf``, a missing number) leaves the rest as whatever the memory held
(measured: ``range="-1 nan"`` became [−1, 0], ``range="-inf inf"`` [0, 6.95e-310], a NaN
``diaginertia`` 1e-322, a NaN ``pos`` 2.2e243). :func:`check_numbers` therefore refuses, in
every element armtrack reads (in ``<worldbody>`` and in ``<default>`` classes), any numeric
attribute that is not the right count of plain finite decimal numbers
(:func:`~armtrack.models.urdf_source.parse_number`), and the values no rigid body has: a zero
quaternion or axis, a negative mass, inertia or density, a range with lower > upper.

:func:`resolve` gives an element's attributes as MuJoCo applies its defaults (the element's
``class``, else the ``childclass`` of the nearest body above that has one, else the top-level
default; a nested class inherits its parent's values). :func:`expected_joints` and
:func:`expected_gravity` are the joints and gravity the text describes, in SI units:

* a hinge's ``range`` is in degrees unless ``<compiler angle="radian">`` (a slide's always in
  metres); a joint is limited when ``limited="true"``, or when ``limited`` is absent or ``auto``,
  the compiler's ``autolimits`` is true (MuJoCo's default) and it has a ``range``;
* the effort limit is ``actuatorfrcrange`` (limited likewise by ``actuatorfrclimited``); armtrack's
  torque limits are symmetric, so the range must contain 0 and the smaller bound is used;
* gravity is ``<option gravity>`` (default (0, 0, −9.81) m/s²), zero with ``<flag gravity="disable">``.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from armtrack.errors import DynamicsLintError, UnsupportedRobotError, URDFParseError
from armtrack.models.urdf_source import parse_number

_POSE = {"pos": 3, "quat": 4, "axisangle": 4, "euler": 3, "xyaxes": 6, "zaxis": 3}
ORIENTATIONS = ("quat", "axisangle", "euler", "xyaxes", "zaxis")
#: numeric attributes read per element: a count, a (min, max) count, or "int" (one integer)
Spec = int | tuple[int, int] | Literal["int"]
NUMBERS: dict[str, dict[str, Spec]] = {
    "body": {**_POSE, "gravcomp": 1},
    "inertial": {**_POSE, "mass": 1, "diaginertia": 3, "fullinertia": 6},
    "joint": {"pos": 3, "axis": 3, "range": 2, "actuatorfrcrange": 2, "damping": 1, "armature": 1,
              "frictionloss": 1, "stiffness": 1, "springref": 1, "ref": 1, "margin": 1, "springdamper": 2},
    "geom": {**_POSE, "size": (1, 3), "fromto": 6, "density": 1, "mass": 1, "rgba": 4,
             "contype": "int", "conaffinity": "int", "group": "int"},
    "site": {**_POSE, "size": (1, 3), "fromto": 6, "rgba": 4, "group": "int"},
    "compiler": {"boundmass": 1, "boundinertia": 1, "settotalmass": 1},
    "option": {"gravity": 3, "wind": 3, "magnetic": 3, "density": 1, "viscosity": 1, "timestep": 1},
}  # fmt: skip
#: attributes whose value may not be negative (a body's mass, inertia, density; a joint's friction terms)
NON_NEGATIVE = {
    "inertial": ("mass", "diaginertia"),
    "geom": ("mass", "density"),
    "joint": ("damping", "armature", "frictionloss"),
}
DEFAULT_GRAVITY = (0.0, 0.0, -9.81)
_WORDS = {1: "one number", 2: "two numbers", 3: "three numbers", 4: "four numbers", 6: "six numbers"}


def _read(text: str, spec: Spec) -> list[float] | None:
    """The numbers of ``text`` if they are what ``spec`` asks for, else None."""
    parsed = [parse_number(p) for p in text.split()]
    values = [v for v in parsed if v is not None]
    if len(values) < len(parsed):
        return None
    if spec == "int":
        return values if len(values) == 1 and float(values[0]).is_integer() else None
    low, high = spec if isinstance(spec, tuple) else (spec, spec)
    return values if low <= len(values) <= high else None


def _expected(spec: int | tuple[int, int] | str) -> str:
    if spec == "int":
        return "one whole number"
    if isinstance(spec, tuple):
        return f"{spec[0]} to {spec[1]} numbers"
    return _WORDS.get(spec, f"{spec} numbers")  # type: ignore[arg-type]


def check_numbers(el: ET.Element, tag: str, where: str, path: Path) -> dict[str, list[float]]:
    """Refuse a malformed or impossible numeric attribute of ``el`` (module docstring); return them read."""
    read: dict[str, list[float]] = {}
    for attr, spec in NUMBERS.get(tag, {}).items():
        text = el.get(attr)
        if text is None:
            continue
        values = _read(text, spec)
        if values is None:
            what = "position" if attr in ("pos", "fromto") else "orientation" if attr in ORIENTATIONS else attr
            raise URDFParseError(
                f"{path}: {where} has {attr}={text!r}: its {what} must be {_expected(spec)}, each a plain finite "
                'decimal number (e.g. "0.5" or "-1e-3"; no nan or inf), separated by spaces. Pinocchio reads '
                "anything else as arbitrary memory; fix the value"
            )
        read[attr] = values
    _check_meaning(read, tag, where, path)
    return read


def _check_meaning(read: dict[str, list[float]], tag: str, where: str, path: Path) -> None:
    """Zero rotations and axes, negative masses, reversed ranges (the values are well-formed)."""
    orientations = [a for a in ORIENTATIONS if a in read]
    if len(orientations) > 1:
        raise URDFParseError(
            f"{path}: {where} has several orientations ({', '.join(orientations)}); MuJoCo refuses that and "
            "Pinocchio would use one of them: keep one"
        )
    zero = [a for a, v in (("quat", read.get("quat")), ("axis", read.get("axis")), ("zaxis", read.get("zaxis")),
            ("axisangle", read.get("axisangle", [1.0])[:3]), ("xyaxes", read.get("xyaxes", [1.0])[:3]))
            if v is not None and not np.linalg.norm(v) > 0]  # fmt: skip
    if "xyaxes" in read and not np.linalg.norm(np.cross(read["xyaxes"][:3], read["xyaxes"][3:])) > 0:
        zero.append("xyaxes")
    if zero:
        raise URDFParseError(
            f"{path}: {where} has {zero[0]}={' '.join(f'{v:g}' for v in read[zero[0]])}, a zero (or degenerate) "
            'vector, which gives no rotation or direction (MuJoCo refuses it); e.g. quat="1 0 0 0" is no rotation'
        )
    for attr in NON_NEGATIVE.get(tag, ()):
        bad = [v for v in read.get(attr, ()) if v < 0]
        if bad:
            kind = "mass" if attr == "mass" else attr
            raise DynamicsLintError(
                f"{path}: {where} has {attr}={' '.join(f'{v:g}' for v in read[attr])}: a negative {kind} "
                f"({bad[0]:g}) is not physical; give the real value (SI units: kg, kg·m², kg/m³, N·m·s/rad)"
            )
    for attr in ("range", "actuatorfrcrange"):
        if attr in read and read[attr][0] > read[attr][1]:
            lo, hi = read[attr]
            raise URDFParseError(f"{path}: {where} has {attr} lower {lo:g} > upper {hi:g}; swap them")


# ---------------------------------------------------------------------- defaults
Classes = dict[str, dict[str, dict[str, str]]]


def default_classes(root: ET.Element, path: Path) -> Classes:
    """class name → element tag → attributes, with inheritance (the top-level class is ``main``)."""
    table: Classes = {}
    stack: list[tuple[ET.Element, dict[str, dict[str, str]], str]] = [(d, {}, "main") for d in root.findall("default")]
    while stack:
        node, inherited, name = stack.pop()
        own = {tag: dict(attrs) for tag, attrs in inherited.items()}
        for child in node:
            if child.tag != "default":
                own.setdefault(child.tag, {}).update(child.attrib)
        if name in table and name != "main":
            raise URDFParseError(f"{path}: default class '{name}' is defined twice; rename one")
        table.setdefault(name, {})
        for tag, attrs in own.items():
            table[name].setdefault(tag, {}).update(attrs)
        for child in node.findall("default"):
            cls = child.get("class")
            if not cls:
                raise URDFParseError(f'{path}: a nested <default> has no class name; add class="..."')
            stack.append((child, own, cls))
    return table


def resolve(el: ET.Element, tag: str, childclass: str | None, classes: Classes, path: Path) -> dict[str, str]:
    """``el``'s attributes with MuJoCo's defaults filled in (module docstring)."""
    cls = el.get("class") or childclass or "main"
    if cls != "main" and cls not in classes:
        raise URDFParseError(
            f"{path}: <{tag} {el.get('name') or ''}> uses class '{cls}', which no <default> defines; "
            f"defined: {sorted(classes) or 'none'}"
        )
    return {**classes.get(cls, {}).get(tag, {}), **el.attrib}


@dataclass(frozen=True)
class BodyInfo:
    """A ``<body>`` of the worldbody: the element, its ``childclass`` in force, its joints
    (resolved attributes) and the name of the body whose joint moves it (None: the world)."""

    element: ET.Element
    childclass: str | None
    joints: tuple[dict[str, str], ...]
    moved_by: str | None


def worldbody(root: ET.Element, path: Path) -> ET.Element:
    """The ``<worldbody>`` of an MJCF file (refused when there is none)."""
    found = root.find("worldbody")
    if found is None:
        raise URDFParseError(f"{path}: the MJCF file has no <worldbody>; an arm's bodies belong in one")
    return found


def bodies(root: ET.Element, classes: Classes, path: Path) -> Iterator[BodyInfo]:
    """Every ``<body>`` under ``<worldbody>``, parents first."""
    stack: list[tuple[ET.Element, str | None, str | None]] = [
        (b, None, None) for b in reversed(worldbody(root, path).findall("body"))
    ]
    while stack:
        body, inherited, moved_by = stack.pop()
        childclass = body.get("childclass") or inherited
        joints = tuple(resolve(j, "joint", childclass, classes, path) for j in body.findall("joint"))
        yield BodyInfo(body, childclass, joints, moved_by)
        here = body.get("name") if joints else moved_by
        stack.extend((b, childclass, here) for b in reversed(body.findall("body")))


# ---------------------------------------------------------------------- what the text says
@dataclass(frozen=True)
class MjcfJoint:
    """A joint as the text describes it, SI units: ``kind`` revolute/prismatic, ``axis`` (3,)
    unit vector in the body frame, limits (±inf when unlimited), effort limit (inf when none)."""

    name: str
    kind: str
    axis: np.ndarray
    lower: float
    upper: float
    effort: float
    damping: float
    armature: float
    friction: float


def _compiler(root: ET.Element) -> dict[str, str]:
    out: dict[str, str] = {}
    for c in root.findall("compiler"):
        out.update(c.attrib)
    return out


def _limited(joint: dict[str, str], flag: str, has_range: bool, autolimits: bool, path: Path) -> bool:
    value = joint.get(flag, "auto")
    if value not in ("true", "false", "auto"):
        raise URDFParseError(f"{path}: joint '{joint.get('name')}' has {flag}={value!r}; use true, false or auto")
    if value == "auto" and has_range and not autolimits:
        raise URDFParseError(
            f"{path}: joint '{joint.get('name')}' has a range but {flag} is not set and the compiler's "
            'autolimits is false (MuJoCo refuses this); write limited="true" or "false", or autolimits="true"'
        )
    return value == "true" or (value == "auto" and has_range)


def expected_joints(root: ET.Element, classes: Classes, path: Path) -> list[MjcfJoint]:
    """The hinge and slide joints of the worldbody, in file order (module docstring)."""
    compiler = _compiler(root)
    degree = compiler.get("angle", "degree") != "radian"
    autolimits = compiler.get("autolimits", "true") == "true"
    out = []
    for info in bodies(root, classes, path):
        for j in info.joints:
            kind = {"hinge": "revolute", "slide": "prismatic"}.get(j.get("type", "hinge"), "other")
            axis = np.array([float(x) for x in j.get("axis", "0 0 1").split()])
            lo, hi = (float(x) for x in j["range"].split()) if "range" in j else (-math.inf, math.inf)
            if _limited(j, "limited", "range" in j, autolimits, path):
                scale = math.pi / 180.0 if degree and kind == "revolute" else 1.0
                lo, hi = lo * scale, hi * scale
            else:
                lo, hi = -math.inf, math.inf
            effort = math.inf
            if _limited(j, "actuatorfrclimited", "actuatorfrcrange" in j, autolimits, path):
                f_lo, f_hi = (float(x) for x in j["actuatorfrcrange"].split())
                if not f_lo <= 0 <= f_hi:
                    raise UnsupportedRobotError(
                        f"{path}: joint '{j.get('name')}' has actuatorfrcrange=[{f_lo:g}, {f_hi:g}] N·m, which "
                        "does not contain 0; armtrack's torque limits are symmetric, ±τ_max"
                    )
                effort = min(-f_lo, f_hi)
            out.append(MjcfJoint(
                name=j.get("name", ""), kind=kind, axis=axis / np.linalg.norm(axis), lower=lo, upper=hi,
                effort=effort, damping=float(j.get("damping", 0.0)), armature=float(j.get("armature", 0.0)),
                friction=float(j.get("frictionloss", 0.0)),
            ))  # fmt: skip
    return out


def expected_gravity(root: ET.Element) -> np.ndarray:
    """Gravity (3,) in m/s² (module docstring)."""
    gravity = np.array(DEFAULT_GRAVITY)
    for option in root.findall("option"):
        if "gravity" in option.attrib:
            gravity = np.array([float(x) for x in option.get("gravity", "").split()])
        for flag in option.findall("flag"):
            if flag.get("gravity") == "disable":
                return np.zeros(3)
    return gravity


__all__ = [
    "NUMBERS",
    "BodyInfo",
    "MjcfJoint",
    "bodies",
    "check_numbers",
    "default_classes",
    "expected_gravity",
    "expected_joints",
    "resolve",
]
