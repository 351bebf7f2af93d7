"""What a (linted) URDF's text says the model is, as an :class:`~armtrack.models.verify.ExpectedModel`.

Computed with numpy alone, independently of Pinocchio, in the frames Pinocchio uses: a
moving joint's frame is its child link's frame; a link welded by fixed joints belongs to the
body of the nearest moving joint above it, at the product of the fixed joints' origins.
A URDF ``<origin xyz rpy>`` is the transform T = (R, p) with R = Rz(yaw) Ry(pitch) Rx(roll);
an ``<inertial>`` at origin (R_o, c) with tensor I contributes mass m, centre of mass c and
inertia R_o I R_oᵀ about it. Merging bodies (masses mᵢ, centres cᵢ, inertias Iᵢ in one frame):

    m = Σ mᵢ,   c = Σ mᵢ cᵢ / m,   I = Σ [Iᵢ + mᵢ (|dᵢ|² 𝟙 − dᵢ dᵢᵀ)],   dᵢ = cᵢ − c
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from armtrack.models.lint import SUPPORTED_JOINTS
from armtrack.models.urdf_source import UrdfSource, attribute, child, number, vector
from armtrack.models.verify import ExpectedBody, ExpectedFrame, ExpectedJoint, ExpectedModel


def rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), ``(3, 3)``, for ``rpy = (roll, pitch, yaw)`` in rad."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _origin(el: ET.Element, source: UrdfSource) -> np.ndarray:
    """The ``<origin>`` child of ``el`` as a 4×4 transform (identity when absent)."""
    origin = el.find("origin")
    T = np.eye(4)
    xyz = vector(origin, "xyz", source.path, "<origin>")
    rpy = vector(origin, "rpy", source.path, "<origin>")
    if rpy is not None:
        T[:3, :3] = rpy_matrix(rpy)
    if xyz is not None:
        T[:3, 3] = xyz
    return T


def _merge(parts: list[tuple[float, np.ndarray, np.ndarray]]) -> tuple[float, np.ndarray, np.ndarray]:
    mass = sum(m for m, _, _ in parts)
    com = sum((m * c for m, c, _ in parts), np.zeros(3)) / mass if mass > 0 else np.zeros(3)
    inertia = np.zeros((3, 3))
    for m, c, inertia_i in parts:
        d = c - com
        inertia += inertia_i + m * (d @ d * np.eye(3) - np.outer(d, d))
    return mass, com, inertia


def _link_inertial(link: ET.Element, T: np.ndarray, source: UrdfSource) -> tuple[float, np.ndarray, np.ndarray] | None:
    el = link.find("inertial")
    if el is None:
        return None
    path, where = source.path, "<inertial>"
    mass = number(child(el, "mass", path, where), "value", path, where)
    inertia = child(el, "inertia", path, where)
    i = {k: number(inertia, k, path, where) for k in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")}
    tensor = np.array([[i["ixx"], i["ixy"], i["ixz"]], [i["ixy"], i["iyy"], i["iyz"]], [i["ixz"], i["iyz"], i["izz"]]])
    Tin = T @ _origin(el, source)
    R = Tin[:3, :3]
    return mass, Tin[:3, 3], R @ tensor @ R.T


def _joint(
    j: ET.Element, parent: str | None, placement: np.ndarray, body: ExpectedBody, source: UrdfSource
) -> ExpectedJoint:
    path, kind = source.path, j.get("type", "")
    axis = vector(j.find("axis"), "xyz", path, "<axis>")
    axis = np.array([1.0, 0.0, 0.0]) if axis is None else axis / np.linalg.norm(axis)
    limit, dyn = j.find("limit"), j.find("dynamics")
    limits: dict[str, float | None] = {}
    if limit is not None:
        limits = {a: number(limit, a, path, "<limit>") for a in ("effort", "velocity")}
        if kind != "continuous":
            limits.update({a: number(limit, a, path, "<limit>", default=0.0) for a in ("lower", "upper")})
    damping = 0.0 if dyn is None else number(dyn, "damping", path, "<dynamics>", default=0.0)
    friction = 0.0 if dyn is None else number(dyn, "friction", path, "<dynamics>", default=0.0)
    return ExpectedJoint(
        name=j.get("name", ""),
        kind=kind,
        parent=parent,
        placement=placement,
        axis=axis,
        body=body,
        damping=damping,
        friction=friction,
        **limits,
    )


def expected_from_urdf(source: UrdfSource) -> ExpectedModel:
    """The :class:`ExpectedModel` of a URDF that passed :func:`~armtrack.models.lint.lint_urdf`."""
    root, path = source.root, source.path

    def link_of(j: ET.Element, end: str) -> str:  # the link named by a joint's <parent> or <child>
        return attribute(child(j, end, path, "a <joint>"), "link", path, f"a joint's <{end}>")

    links = {attribute(link, "name", path, "a <link>"): link for link in root.findall("link")}
    children: dict[str, list[ET.Element]] = {}
    child_links = set()
    for j in root.findall("joint"):
        children.setdefault(link_of(j, "parent"), []).append(j)
        child_links.add(link_of(j, "child"))
    base = next(name for name in links if name not in child_links)
    # link → (moving joint whose body holds it, or None for the base; link frame in that joint's frame)
    where: dict[str, tuple[str | None, np.ndarray]] = {base: (None, np.eye(4))}
    moving: list[tuple[ET.Element, str | None, np.ndarray]] = []
    stack = [base]
    while stack:
        link = stack.pop()
        body, T = where[link]
        for j in children.get(link, []):
            below, T_child = link_of(j, "child"), T @ _origin(j, source)
            if j.get("type") in SUPPORTED_JOINTS:
                moving.append((j, body, T_child))
                where[below] = (attribute(j, "name", path, "a <joint>"), np.eye(4))
            else:
                where[below] = (body, T_child)
            stack.append(below)
    joints = []
    for j, parent, placement in moving:
        name = j.get("name")
        held = [n for n, (b, _) in where.items() if b == name]
        parts = [p for n in held if (p := _link_inertial(links[n], where[n][1], source)) is not None]
        mass, com, inertia = _merge(parts)
        moved = ExpectedBody(mass=mass, com=com, inertia=inertia, links=tuple(held))
        joints.append(_joint(j, parent, placement, moved, source))
    frames = tuple(ExpectedFrame(name, b, T) for name, (b, T) in where.items())
    return ExpectedModel(source=str(source.path), joints=tuple(joints), frames=frames)


__all__ = ["expected_from_urdf", "rpy_matrix"]
