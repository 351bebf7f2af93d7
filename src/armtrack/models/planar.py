"""Generator of n-link planar arms as URDF, written with yourdfpy.

Geometry convention (the paper's arm): the arm moves in the vertical y–z plane, every joint
rotates about +x, and link *i* points along its own +y axis. At q = 0 every link is
horizontal, and a positive angle lifts the link, so with world gravity along −z the
gravity torque of a link is ``m g lc cos(q1 + … + qi)``: angles are measured from the
horizontal, as in the paper.

Each link's inertia tensor about its centre of mass is ``diag(I, I/100, I)`` in the link
frame. Only ``ixx = I`` (about the joint axis) enters planar dynamics; the other two are
chosen so that the tensor is positive definite and physically consistent (triangle
inequality), as the dynamics lint requires.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from lxml import etree

from armtrack.errors import OverwriteError, ShapeError

if TYPE_CHECKING:  # imported where a URDF is written: yourdfpy pulls in trimesh and networkx
    import yourdfpy  # (1.6 s), which every command and every worker process would pay on start

_LINK_RADIUS = 0.025  # m, visual only
_COLORS = ((0.20, 0.45, 0.80, 1.0), (0.85, 0.40, 0.15, 1.0), (0.25, 0.65, 0.35, 1.0))


def _origin(xyz: Sequence[float] = (0.0, 0.0, 0.0), roll: float = 0.0) -> np.ndarray:
    """Homogeneous transform: rotation ``roll`` about x, then translation ``xyz``."""
    c, s = np.cos(roll), np.sin(roll)
    T = np.eye(4)
    T[1:3, 1:3] = [[c, -s], [s, c]]
    T[:3, 3] = xyz
    return T


def _per_link(value: float | Sequence[float], n: int, name: str) -> list[float]:
    arr = (
        np.broadcast_to(np.asarray(value, dtype=float), (n,))
        if np.ndim(value) == 0
        else (np.asarray(value, dtype=float))
    )
    if arr.shape != (n,):
        raise ShapeError(f"planar_arm: {name} must be a scalar or have {n} entries, got {arr.shape}")
    return [float(x) for x in arr]


def planar_arm(
    n: int,
    *,
    masses: float | Sequence[float] = 5.0,
    lengths: float | Sequence[float] = 0.5,
    coms: float | Sequence[float] | None = None,
    inertias: float | Sequence[float] = 0.104,
    name: str | None = None,
    effort_limit: float = 500.0,
    velocity_limit: float = 10.0,
    position_limit: float = np.pi,
    path: str | Path | None = None,
    overwrite: bool = False,
) -> str:
    """Return (and optionally write) the URDF text of an ``n``-link planar arm.

    Args:
        n: number of links and revolute joints (``joint1`` … ``joint{n}``), n ≥ 1.
        masses: link masses m_i (kg), a scalar for all links or one per link.
        lengths: link lengths l_i (m).
        coms: distance lc_i from joint i to the centre of mass of link i (m); default l_i/2.
        inertias: moment of inertia I_i of link i about its centre of mass, about the joint
            axis (kg·m²).
        name: robot name; default ``planar_{n}link``.
        effort_limit, velocity_limit: per-joint limits written to the URDF (N·m, rad/s).
        position_limit: joints are limited to [−position_limit, position_limit] (rad).
        path: if given, the URDF is also written there.
        overwrite: allow replacing an existing file at ``path``.

    The default parameters with ``n=2`` are the paper's Table 1; ``urdf/two_link_arm.urdf``
    is exactly ``planar_arm(2, name="two_link_arm")``.
    """
    if int(n) != n or n < 1:
        raise ShapeError(f"planar_arm: n must be a positive integer, got {n!r}")
    n = int(n)
    m = _per_link(masses, n, "masses")
    lengths_ = _per_link(lengths, n, "lengths")
    lc = _per_link([x / 2 for x in lengths_] if coms is None else coms, n, "coms")
    inertia = _per_link(inertias, n, "inertias")

    links = [_base_link()] + [_link(i, m[i], lc[i], inertia[i], lengths_[i]) for i in range(n)]
    limit = (effort_limit, velocity_limit, position_limit)
    joints = [_joint(i, 0.0 if i == 0 else lengths_[i - 1], limit) for i in range(n)]
    import yourdfpy

    robot = yourdfpy.Robot(name=name or f"planar_{n}link", links=links, joints=joints)
    urdf = yourdfpy.URDF(robot=robot, build_scene_graph=False, load_meshes=False)
    text = etree.tostring(urdf.write_xml(), pretty_print=True, xml_declaration=True, encoding="utf-8")
    text = text.decode()
    if path is not None:
        path = Path(path)
        if path.exists() and not overwrite:
            raise OverwriteError(f"{path} exists; pass overwrite=True to replace it")
        path.write_text(text)
    return text


def _base_link() -> yourdfpy.Link:
    """The fixed base: a grey 0.1 m cube under the first joint."""
    import yourdfpy

    return yourdfpy.Link(
        name="base_link",
        visuals=[
            yourdfpy.Visual(
                name="base_visual",
                origin=_origin((0.0, 0.0, -0.05)),
                geometry=yourdfpy.Geometry(box=yourdfpy.Box(size=np.array([0.1, 0.1, 0.1]))),
                material=yourdfpy.Material(name="grey", color=yourdfpy.Color(np.array([0.5] * 3 + [1.0]))),
            )
        ],
    )


def _link(i: int, mass: float, lc: float, inertia: float, length: float) -> yourdfpy.Link:
    """Link i + 1 along +y: mass (kg), centre of mass at lc (m), moment of inertia about the
    joint axis (kg·m²), drawn as a cylinder of the link's length (m)."""
    import yourdfpy

    color = _COLORS[i % len(_COLORS)]
    return yourdfpy.Link(
        name=f"link{i + 1}",
        inertial=yourdfpy.Inertial(
            origin=_origin((0.0, lc, 0.0)),
            mass=mass,
            inertia=np.diag([inertia, inertia / 100.0, inertia]),
        ),
        visuals=[
            yourdfpy.Visual(
                name=f"link{i + 1}_visual",
                # a cylinder's axis is its local z; roll −π/2 turns it onto +y
                origin=_origin((0.0, length / 2, 0.0), roll=-np.pi / 2),
                geometry=yourdfpy.Geometry(cylinder=yourdfpy.Cylinder(radius=_LINK_RADIUS, length=length)),
                material=yourdfpy.Material(name=f"link{i + 1}_color", color=yourdfpy.Color(np.array(color))),
            )
        ],
    )


def _joint(i: int, offset: float, limit: tuple[float, float, float]) -> yourdfpy.Joint:
    """Revolute joint i + 1 about x, ``offset`` (m) along the previous link; ``limit`` is
    (effort N·m, velocity rad/s, position rad: the range [−position, position])."""
    import yourdfpy

    effort, velocity, position = limit
    return yourdfpy.Joint(
        name=f"joint{i + 1}",
        type="revolute",
        parent="base_link" if i == 0 else f"link{i}",
        child=f"link{i + 1}",
        origin=_origin((0.0, offset, 0.0)),
        axis=np.array([1.0, 0.0, 0.0]),
        limit=yourdfpy.Limit(effort=effort, velocity=velocity, lower=-position, upper=position),
    )
