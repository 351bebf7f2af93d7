"""Checks of a URDF file before Pinocchio sees it.

Pinocchio accepts URDFs whose mass matrix is singular (a moving link without mass) and
reports malformed files with parser messages from deep inside C++. The checks here read the
XML with the standard library and explain, with file, link and joint names, what is wrong
and how to fix it.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from armtrack.errors import (
    ArmtrackFileNotFoundError,
    DynamicsLintError,
    UnsupportedRobotError,
    URDFParseError,
)

SUPPORTED_JOINTS = ("revolute", "continuous", "prismatic")
_IGNORED_JOINTS = ("fixed",)
_UNSUPPORTED_JOINTS = ("floating", "planar")


@dataclass(frozen=True)
class JointInfo:
    """One ``<joint>`` of a URDF: name, type, parent link and child link."""

    name: str
    type: str
    parent: str
    child: str


@dataclass(frozen=True)
class LinkInertial:
    """The ``<inertial>`` of a link: mass (kg) and inertia tensor about the COM (kg·m²)."""

    mass: float
    inertia: np.ndarray  # (3, 3)


def read_urdf(path: str | Path) -> ET.Element:
    """Parse a URDF file; raise clear errors for a missing file or malformed XML."""
    path = Path(path)
    if not path.is_file():
        raise ArmtrackFileNotFoundError(
            f"URDF file not found: {path} (resolved to {path.resolve()}); "
            "check the path, or use Robot.from_example(name) for example-robot-data robots"
        )
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        line, col = exc.position
        raise URDFParseError(
            f"{path} is not well-formed XML (line {line}, column {col}): {exc}; "
            "fix the file (an unclosed tag or a stray character?)"
        ) from exc
    if root.tag != "robot":
        raise URDFParseError(f"{path}: the root element is <{root.tag}>, a URDF needs <robot>")
    return root


def _inertial(link: ET.Element, path: Path) -> LinkInertial | None:
    el = link.find("inertial")
    if el is None:
        return None
    name = link.get("name")
    mass_el, inertia_el = el.find("mass"), el.find("inertia")
    try:
        mass = float(mass_el.get("value")) if mass_el is not None else 0.0
        keys = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
        i = {k: float(inertia_el.get(k, 0.0)) if inertia_el is not None else 0.0 for k in keys}
    except (TypeError, ValueError) as exc:
        raise URDFParseError(f"{path}: link '{name}' has a non-numeric <inertial> value: {exc}") from exc
    tensor = np.array([[i["ixx"], i["ixy"], i["ixz"]], [i["ixy"], i["iyy"], i["iyz"]], [i["ixz"], i["iyz"], i["izz"]]])
    return LinkInertial(mass=mass, inertia=tensor)


def _check_tree(path: Path, link_names: list[str | None], joints: list[JointInfo]) -> None:
    """The links and joints must form one tree (Pinocchio's parser otherwise fails with a bare
    "does not contain a valid URDF model", or silently drops the joints)."""
    links = list(dict.fromkeys(link_names))
    for kind, names in (("link", link_names), ("joint", [j.name for j in joints])):
        dup = sorted({n for n in names if names.count(n) > 1}, key=str)
        if dup:
            raise URDFParseError(f"{path}: {kind} names must be unique; {dup} appear more than once")
    parents: dict[str, list[str]] = {}
    for j in joints:
        parents.setdefault(j.child, []).append(j.name)
    for child, names in parents.items():
        if len(names) > 1:
            raise URDFParseError(f"{path}: link '{child}' is the child of several joints {names}; a URDF is a tree")
    roots = [name for name in links if name not in parents]
    if len(roots) != 1:
        raise URDFParseError(
            f"{path}: a URDF is a tree with exactly one root link (a link that is no joint's child); "
            f"found {roots or 'none'}. Connect every link to the arm with a joint"
        )
    reached, stack = set(roots), list(roots)
    while stack:
        link = stack.pop()
        for j in joints:
            if j.parent == link and j.child not in reached:
                reached.add(j.child)
                stack.append(j.child)
    unreached = [name for name in links if name not in reached]
    if unreached:
        raise URDFParseError(
            f"{path}: links {unreached} are not connected to the root link '{roots[0]}' "
            "(a cycle of joints?); a URDF is a tree"
        )


def _check_limits(path: Path, joint: ET.Element) -> None:
    """A revolute or prismatic joint's ``<limit lower upper>`` must be numbers with lower ≤ upper."""
    limit = joint.find("limit")
    if joint.get("type") not in ("revolute", "prismatic") or limit is None:
        return
    try:
        lower, upper = float(limit.get("lower", 0.0)), float(limit.get("upper", 0.0))
    except ValueError as exc:
        raise URDFParseError(f"{path}: joint '{joint.get('name')}' has a non-numeric <limit>: {exc}") from exc
    if lower > upper:
        raise URDFParseError(
            f"{path}: joint '{joint.get('name')}' has lower limit {lower} > upper limit {upper}; swap them"
        )


def lint_urdf(path: str | Path) -> list[JointInfo]:
    """Check that a URDF describes a fixed-base arm whose mass matrix can be positive definite.

    Checks, in order: the file exists and is XML with a ``<robot>`` root; every joint is
    revolute, continuous, prismatic or fixed (floating and planar joints are refused: armtrack
    controls fixed-base arms); at least one joint moves; links and joints form one tree
    (unique names, one root link, every link connected to it); every link has a non-negative mass
    and a positive-semidefinite inertia tensor; every rigid body moved by a joint (its child
    link together with the links welded to it by fixed joints) has inertial data and a
    positive mass.

    Returns:
        The moving joints, in file order.
    """
    path = Path(path)
    root = read_urdf(path)
    links = {link.get("name"): link for link in root.findall("link")}
    joints: list[JointInfo] = []
    for j in root.findall("joint"):
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None:
            raise URDFParseError(f"{path}: joint '{j.get('name')}' lacks a <parent> or <child> element")
        joints.append(JointInfo(j.get("name", ""), j.get("type", ""), parent.get("link", ""), child.get("link", "")))

    for j in joints:
        if j.type in _UNSUPPORTED_JOINTS:
            raise UnsupportedRobotError(
                f"{path}: joint '{j.name}' is {j.type}; armtrack controls fixed-base arms whose "
                f"joints are {', '.join(SUPPORTED_JOINTS)} (or fixed). Remove the {j.type} joint "
                "(weld the base to the world) or lock it"
            )
        if j.type not in SUPPORTED_JOINTS + _IGNORED_JOINTS:
            raise URDFParseError(f"{path}: joint '{j.name}' has unknown type '{j.type}'")
        for end in (j.parent, j.child):
            if end not in links:
                raise URDFParseError(f"{path}: joint '{j.name}' refers to link '{end}', which is not defined")
    for el in root.findall("joint"):
        _check_limits(path, el)

    moving = [j for j in joints if j.type in SUPPORTED_JOINTS]
    if not moving:
        raise UnsupportedRobotError(f"{path}: the robot has no revolute, continuous or prismatic joint to control")
    _check_tree(path, [link.get("name") for link in root.findall("link")], joints)

    inertials = {name: _inertial(link, path) for name, link in links.items()}
    for name, inertial in inertials.items():
        if inertial is None:
            continue
        if inertial.mass < 0:
            raise DynamicsLintError(f"{path}: link '{name}' has negative mass {inertial.mass} kg; masses must be ≥ 0")
        eig = np.linalg.eigvalsh(inertial.inertia)
        scale = max(1.0, float(np.abs(eig).max()))
        if eig.min() < -1e-12 * scale:
            raise DynamicsLintError(
                f"{path}: link '{name}' has an inertia tensor that is not positive semidefinite "
                f"(eigenvalues {np.round(eig, 9).tolist()} kg·m²); check the signs of ixy, ixz, iyz "
                "and that ixx, iyy, izz are the moments about the centre of mass"
            )

    welded: dict[str, list[str]] = {}
    for j in joints:
        if j.type == "fixed":
            welded.setdefault(j.parent, []).append(j.child)

    for j in moving:
        body, stack = [], [j.child]
        while stack:
            link = stack.pop()
            body.append(link)
            stack.extend(welded.get(link, []))
        data = [inertials[b] for b in body if inertials[b] is not None]
        if not data:
            raise DynamicsLintError(
                f"{path}: link '{j.child}', moved by joint '{j.name}', has no <inertial> element "
                "(nor does any link welded to it), so the mass matrix would be singular; "
                "add <inertial> with its mass, centre of mass and inertia, or lock the joint"
            )
        if sum(d.mass for d in data) <= 0:
            raise DynamicsLintError(
                f"{path}: link '{j.child}', moved by joint '{j.name}', has zero mass "
                f"(links in that rigid body: {body}), so the mass matrix would be singular; "
                "give the link its real mass and inertia, or lock the joint"
            )
    return moving
