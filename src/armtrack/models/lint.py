"""Checks of a URDF file before Pinocchio sees it.

Pinocchio accepts URDFs whose mass matrix is singular (a moving link without mass) and
reports malformed files with parser messages from deep inside C++. The checks here read the
XML with the standard library and explain, with file, link and joint names, what is wrong
and how to fix it.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from armtrack.errors import (
    DynamicsLintError,
    UnsupportedRobotError,
    URDFParseError,
)
from armtrack.models.urdf_source import UrdfSource, attribute, number, read_urdf_source, vector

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
    """Parse a URDF file (see :func:`~armtrack.models.urdf_source.read_urdf_source`); the ``<robot>`` element."""
    return read_urdf_source(path).root


_INERTIA_KEYS = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
#: relative tolerance of the triangle inequality on principal moments of inertia
TRIANGLE_RTOL = 1e-6


def _number(el: ET.Element, attr: str, path: Path, where: str, default: float | None = None) -> float:
    return number(el, attr, path, where, default)


def _vector3(el: ET.Element | None, attr: str, path: Path, where: str) -> np.ndarray | None:
    return vector(el, attr, path, where)


def _check_origin(parent: ET.Element, path: Path, where: str) -> None:
    origin = parent.find("origin")
    for attr in ("xyz", "rpy"):
        _vector3(origin, attr, path, f"the <origin> of {where}")


def _inertial(link: ET.Element, path: Path) -> LinkInertial | None:
    """The link's ``<inertial>``, or None. Mass and all six inertia entries are required:
    urdfdom drops an ``<inertial>`` without ``<mass>`` and zeroes a tensor with a missing entry,
    which would silently change the dynamics."""
    el = link.find("inertial")
    if el is None:
        return None
    where = f"the <inertial> of link '{link.get('name')}'"
    mass_el, inertia_el = el.find("mass"), el.find("inertia")
    if mass_el is None or inertia_el is None:
        missing = "<mass value=...>" if mass_el is None else "<inertia ixx=... izz=...>"
        raise URDFParseError(f"{path}: {where} lacks {missing}; give the link's mass (kg) and inertia (kg·m²)")
    mass = _number(mass_el, "value", path, f"<mass> in {where}")
    i = {k: _number(inertia_el, k, path, f"<inertia> in {where}") for k in _INERTIA_KEYS}
    _check_origin(el, path, where)
    tensor = np.array([[i["ixx"], i["ixy"], i["ixz"]], [i["ixy"], i["iyy"], i["iyz"]], [i["ixz"], i["iyz"], i["izz"]]])
    return LinkInertial(mass=mass, inertia=tensor)


def _check_tree(path: Path, link_names: list[str | None], joints: list[JointInfo]) -> None:
    """The links and joints must form one tree (Pinocchio's parser otherwise fails with a bare
    "does not contain a valid URDF model", or silently drops the joints)."""
    links = list(dict.fromkeys(link_names))
    groups: tuple[tuple[str, Sequence[str | None]], ...] = (("link", link_names), ("joint", [j.name for j in joints]))
    for kind, names in groups:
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


def _check_joint(path: Path, joint: ET.Element) -> None:
    """Origin, axis and limits of one ``<joint>``, as urdfdom requires them.

    A moving joint's ``<axis xyz>`` must be a non-zero vector (Pinocchio would silently build a
    joint that moves nothing); a revolute or prismatic joint needs ``<limit effort velocity>``
    (``lower``/``upper`` default to 0) with lower ≤ upper.
    """
    name, kind = joint.get("name"), joint.get("type")
    where = f"joint '{name}'"
    _check_origin(joint, path, where)
    axis_el = joint.find("axis")
    if kind in SUPPORTED_JOINTS and axis_el is not None:
        axis = _vector3(axis_el, "xyz", path, f"the <axis> of {where}")
        if axis is None or not np.linalg.norm(axis) > 0:
            problem = "has no xyz attribute" if axis is None else "is the zero vector"
            raise URDFParseError(
                f"{path}: the <axis> of {where} {problem}, so the joint would move nothing; "
                'give its direction, e.g. <axis xyz="0 0 1"/>'
            )
    dynamics = joint.find("dynamics")
    for attr in ("damping", "friction"):
        if dynamics is not None:
            _number(dynamics, attr, path, f"the <dynamics> of {where}", default=0.0)
    limit = joint.find("limit")
    if kind == "continuous" and limit is not None:
        for attr in ("effort", "velocity"):
            _number(limit, attr, path, f"the <limit> of {where}")
    if kind not in ("revolute", "prismatic"):
        return
    if limit is None:
        raise URDFParseError(
            f"{path}: {where} is {kind} but has no <limit>; add "
            '<limit lower="..." upper="..." effort="..." velocity="..."/> (or make it continuous)'
        )
    for attr in ("effort", "velocity"):
        _number(limit, attr, path, f"the <limit> of {where}")
    lower = _number(limit, "lower", path, f"the <limit> of {where}", default=0.0)
    upper = _number(limit, "upper", path, f"the <limit> of {where}", default=0.0)
    if lower > upper:
        raise URDFParseError(f"{path}: {where} has lower limit {lower} > upper limit {upper}; swap them")


def _check_geometry(path: Path, link: ET.Element) -> None:
    """Origins and sizes of every ``<visual>`` and ``<collision>`` of ``link`` are finite numbers
    (urdfdom drops a visual whose origin it cannot read; the viewer would draw NaN)."""
    name = link.get("name")
    for kind in ("visual", "collision"):
        for k, el in enumerate(link.findall(kind), start=1):
            where = f"<{kind}> number {k} of link '{name}'"
            _check_origin(el, path, f"the {where}")
            geometry = el.find("geometry")
            for shape in () if geometry is None else list(geometry):
                for attr, size in _SHAPE_NUMBERS.get(shape.tag, ()):
                    if shape.get(attr) is None:
                        continue
                    if size == 1:
                        _number(shape, attr, path, f"<{shape.tag}> in the {where}")
                    else:
                        vector(shape, attr, path, f"<{shape.tag}> in the {where}", size)
            color = el.find("material/color")
            if color is not None:
                vector(color, "rgba", path, f"<color> in the {where}", 4)


_SHAPE_NUMBERS = {
    "box": (("size", 3),),
    "cylinder": (("radius", 1), ("length", 1)),
    "capsule": (("radius", 1), ("length", 1)),
    "sphere": (("radius", 1),),
    "mesh": (("scale", 3),),
}


def mimic_joints(source: UrdfSource) -> dict[str, tuple[str, float, float]]:
    """``{joint: (leader, multiplier, offset)}`` for each joint with a ``<mimic>``
    (q_joint = multiplier · q_leader + offset). Pinocchio's default parser makes such a joint
    independent, so :class:`~armtrack.robot.Robot` accepts it only when both are locked. A
    ``<mimic>`` on a fixed joint is left out: that joint never moves in the URDF's model (a
    simulator plugin may move it; e.g. the grippers of example-robot-data's Talos arm)."""
    path = source.path
    out: dict[str, tuple[str, float, float]] = {}
    names = {j.get("name") for j in source.root.findall("joint")}
    for joint in source.root.findall("joint"):
        mimic = joint.find("mimic")
        if mimic is None or joint.get("type") == "fixed":
            continue
        where = f"the <mimic> of joint '{joint.get('name')}'"
        leader = mimic.get("joint")
        if leader is None or leader not in names:
            raise URDFParseError(f"{path}: {where} names joint {leader!r}, which is not defined")
        multiplier = _number(mimic, "multiplier", path, where, default=1.0)
        offset = _number(mimic, "offset", path, where, default=0.0)
        out[attribute(joint, "name", path, "a <joint>")] = (leader, multiplier, offset)
    return out


def _check_inertial_physics(path: Path, name: str, inertial: LinkInertial) -> None:
    """Mass ≥ 0; inertia tensor positive semidefinite; principal moments obey the triangle
    inequality I₁ ≤ I₂ + I₃ (any rigid body's do); no inertia without mass."""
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
    big = float(eig.max())
    if big > (1 + TRIANGLE_RTOL) * float(eig[0] + eig[1]) and big > 1e-300:
        raise DynamicsLintError(
            f"{path}: link '{name}' has principal moments of inertia {[float(f'{e:.6g}') for e in eig]} kg·m², "
            f"but no rigid body has one moment larger than the sum of the other two ({big:.6g} > "
            f"{eig[0]:.6g} + {eig[1]:.6g}); check ixx, iyy, izz (units kg·m², about the centre of mass)"
        )


def lint_urdf(path: str | Path | UrdfSource) -> list[JointInfo]:
    """Check that a URDF describes a fixed-base arm whose mass matrix can be positive definite.

    Checks, in order: the file exists and is XML with a ``<robot>`` root; the robot, its links
    and joints are named; every joint is revolute, continuous, prismatic or fixed (floating and
    planar joints are refused: armtrack controls fixed-base arms); origins, axes and limits are
    finite numbers, moving axes non-zero, revolute/prismatic joints have a ``<limit>``; at least
    one joint moves; links and joints form one tree (unique names, one root link, every link
    connected to it); every ``<inertial>`` has a finite mass and all six finite inertia entries,
    the mass is non-negative and the inertia tensor positive semidefinite; every rigid body
    moved by a joint (its child link together with the links welded to it by fixed joints) has
    inertial data and a positive mass.

    Returns:
        The moving joints, in file order.
    """
    source = path if isinstance(path, UrdfSource) else read_urdf_source(path)
    path, root = source.path, source.root
    links, joints = _named_links_and_joints(path, root)
    _check_joint_types(path, joints, links)
    for el in root.findall("joint"):
        _check_joint(path, el)
    for link in links.values():
        _check_geometry(path, link)
    mimic_joints(source)

    moving = [j for j in joints if j.type in SUPPORTED_JOINTS]
    if not moving:
        raise UnsupportedRobotError(f"{path}: the robot has no revolute, continuous or prismatic joint to control")
    _check_tree(path, [link.get("name") for link in root.findall("link")], joints)

    inertials = {name: _inertial(link, path) for name, link in links.items()}
    for name, inertial in inertials.items():
        if inertial is not None:
            _check_inertial_physics(path, name, inertial)
    _check_moving_bodies(path, joints, moving, inertials)
    return moving


def _named_links_and_joints(path: Path, root: ET.Element) -> tuple[dict[str, ET.Element], list[JointInfo]]:
    """The links by name and the joints (name, type, parent, child) of a ``<robot>``, every
    element named and every joint with its two ends."""
    if not root.get("name"):
        raise URDFParseError(f'{path}: <robot> has no name; add one, e.g. <robot name="my_arm">')
    for kind in ("link", "joint"):
        for k, el in enumerate(root.findall(kind), start=1):
            if not el.get("name"):
                raise URDFParseError(f"{path}: <{kind}> number {k} in the file has no name attribute; name it")
    links = {link.get("name", ""): link for link in root.findall("link")}
    joints: list[JointInfo] = []
    for j in root.findall("joint"):
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None:
            raise URDFParseError(f"{path}: joint '{j.get('name')}' lacks a <parent> or <child> element")
        joints.append(JointInfo(j.get("name", ""), j.get("type", ""), parent.get("link", ""), child.get("link", "")))
    return links, joints


def _check_joint_types(path: Path, joints: list[JointInfo], links: dict[str, ET.Element]) -> None:
    """Every joint of a supported (or fixed) type, between two defined links."""
    for j in joints:
        if j.type in _UNSUPPORTED_JOINTS:
            raise UnsupportedRobotError(
                f"{path}: joint '{j.name}' is {j.type}; armtrack controls fixed-base arms whose "
                f"joints are {', '.join(SUPPORTED_JOINTS)} (or fixed). Make the {j.type} joint fixed "
                "(weld the base to the world)"
            )
        if j.type not in SUPPORTED_JOINTS + _IGNORED_JOINTS:
            raise URDFParseError(f"{path}: joint '{j.name}' has unknown type '{j.type}'")
        for end in (j.parent, j.child):
            if end not in links:
                raise URDFParseError(f"{path}: joint '{j.name}' refers to link '{end}', which is not defined")


def _check_moving_bodies(
    path: Path, joints: list[JointInfo], moving: list[JointInfo], inertials: dict[str, LinkInertial | None]
) -> None:
    """Every rigid body a joint moves (its child link and the links welded to it) has inertial
    data and a positive mass, and no link has inertia without mass."""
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
        data = [d for d in (inertials[b] for b in body) if d is not None]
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
    for name, inertial in inertials.items():
        if inertial is not None and inertial.mass == 0 and np.abs(inertial.inertia).max() > 0:
            raise DynamicsLintError(
                f"{path}: link '{name}' has mass 0 but a non-zero inertia tensor (largest entry "
                f"{np.abs(inertial.inertia).max():.6g} kg·m²); a body without mass has no inertia. Give its mass, "
                "or set the inertia to zero"
            )
