"""The identified model written back into the robot's own MJCF text, and what that text says
about each moving body (the MJCF counterpart of :mod:`armtrack.identify.urdf`).

What a moving body's own inertia is comes from MuJoCo's compiler (``mujoco.MjModel``), which
resolves the file's defaults, orientation conventions and compiler options exactly as a MuJoCo
user's model has them: the body's mass m, centre of mass ``body_ipos`` and principal inertia
``body_inertia`` about axes ``body_iquat``, all in the body frame. Pinocchio's MJCF parser puts
the frame of the body's joint at the body frame moved by the joint's ``pos`` p_j (same axes), so
in the joint frame the body's 10 parameters are those of (m, c − p_j, R diag(I) Rᵀ).

:func:`write_identified_mjcf` replaces, byte for byte in place, each moving body's ``<inertial>``
(inserted when the body has none, e.g. an inertia MuJoCo took from the geoms) by
``<inertial pos mass fullinertia>`` in the body frame, and sets ``damping``, ``frictionloss`` and
``armature`` on each moving ``<joint>`` (the element's other attributes kept, in their order).
Everything else — comments, defaults, geoms, actuators, formatting — is kept.
"""

from __future__ import annotations

from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
import pinocchio as pin

from armtrack.errors import MissingDependencyError, UnsupportedRobotError, URDFParseError
from armtrack.identify.urdf import MovingLink, _Element, _elements, _indent, _num, _tag_end
from armtrack.models.identified import IDENTIFIED_MJCF


def _mujoco_model(path: Path):
    try:
        import mujoco
    except ImportError:  # pragma: no cover - exercised only without the extra
        raise MissingDependencyError(
            "identifying an MJCF robot needs MuJoCo to read its bodies' inertias: pip install 'armtrack[mujoco]'"
        ) from None
    try:
        return mujoco, mujoco.MjModel.from_xml_path(str(path))
    except ValueError as exc:
        raise URDFParseError(f"MuJoCo could not compile {path}: {exc}") from None


def moving_bodies(mjcf: Path, joint_names: tuple[str, ...]) -> list[MovingLink]:
    """For each moving joint of ``joint_names`` (in that order), the MJCF body it moves, with its
    own 10 parameters in the joint frame (see the module).

    Raises:
        URDFParseError: a joint is not in the file, or moves an unnamed body (nothing to write into).
        MissingDependencyError: MuJoCo is not installed.
    """
    mujoco, model = _mujoco_model(mjcf)
    out = []
    for name in joint_names:
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if jid < 0:
            raise URDFParseError(f"{mjcf}: no joint '{name}'; the identification's joints are {list(joint_names)}")
        body = int(model.jnt_bodyid[jid])
        body_name = model.body(body).name
        if not body_name:
            raise URDFParseError(
                f"{mjcf}: joint '{name}' moves an unnamed <body>; name it (<body name=...>) so that the identified "
                "inertia can be written into it"
            )
        flat = np.zeros(9)
        mujoco.mju_quat2Mat(flat, model.body_iquat[body])
        R = flat.reshape(3, 3)
        com = model.body_ipos[body] - model.jnt_pos[jid]
        inertia = pin.Inertia(float(model.body_mass[body]), com, R @ np.diag(model.body_inertia[body]) @ R.T)
        out.append(MovingLink(name, body_name, np.array(inertia.toDynamicParameters())))
    return out


def joint_positions(mjcf: Path, joint_names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Each joint's ``pos`` p_j in its body's frame ``(3,)`` (m), as MuJoCo compiled it."""
    mujoco, model = _mujoco_model(mjcf)
    return {n: np.array(model.jnt_pos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)]) for n in joint_names}


def inertial_element(params: np.ndarray, offset: np.ndarray) -> str:
    """``<inertial pos mass fullinertia/>`` in the body frame of the body whose 10 parameters in
    its joint frame are ``params``; ``offset`` is the joint's ``pos`` in the body frame ``(3,)``."""
    body = pin.Inertia.FromDynamicParameters(np.asarray(params, dtype=float))
    c, J = body.lever + np.asarray(offset, dtype=float), body.inertia
    full = (J[0, 0], J[1, 1], J[2, 2], J[0, 1], J[0, 2], J[1, 2])
    return (
        f'<inertial pos="{" ".join(_num(x) for x in c)}" mass="{_num(body.mass)}" '
        f'fullinertia="{" ".join(_num(x) for x in full)}"/>'
    )


def write_identified_mjcf(
    text: str,
    bodies: dict[str, tuple[np.ndarray, np.ndarray]],
    joints: dict[str, tuple[float, float, float]],
) -> str:
    """``text`` with the ``<inertial>`` of each body in ``bodies`` (name → (its own 10 parameters
    in the joint frame, the joint's pos in the body frame)) and the damping, frictionloss and
    armature of each joint in ``joints`` (name → (b, f_c, I_a)) replaced (see the module).

    Raises:
        URDFParseError: a named body or joint is not in the text.
        UnsupportedRobotError: the file has ``<include>`` (the bodies would be in another file).
    """
    data = text.encode("utf-8")
    elements = _elements(data)
    if any(el.name == "include" for el in elements):
        raise UnsupportedRobotError("the MJCF file has <include>: merge the included files into one MJCF file")
    named = {(el.name, el.attrs.get("name")): el for el in elements}
    edits: list[tuple[int, int, str]] = []
    for name, (params, offset) in bodies.items():
        el = _named(named, "body", name)
        edits.append(_inertial_edit(data, el, inertial_element(params, offset)))
    for name, values in joints.items():
        el = _named(named, "joint", name)
        edits.append(_joint_edit(data, el, values))
    out = data
    for start, end, new in sorted(edits, reverse=True):
        out = out[:start] + new.encode("utf-8") + out[end:]
    return out.decode("utf-8")


def _named(named: dict, kind: str, name: str) -> _Element:
    el = named.get((kind, name))
    if el is None:
        raise URDFParseError(f"the MJCF file has no <{kind} name='{name}'> to write the identified values into")
    return el


def _inertial_edit(data: bytes, body: _Element, new: str) -> tuple[int, int, str]:
    child = next((c for c in body.children or () if c.name == "inertial"), None)
    if child is not None:
        return child.start, child.end, new
    if body.children:
        first = body.children[0]
        indent = _indent(data, first.start)
        return first.start, first.start, new + "\n" + indent
    close = data.rfind(b"</", body.start, body.end)
    if close < 0:  # <body name="x" .../>
        indent = _indent(data, body.start)
        return body.end - 2, body.end, f">\n{indent}  {new}\n{indent}</body>"
    return close, close, f"  {new}\n{_indent(data, body.start)}"


def _joint_edit(data: bytes, joint: _Element, values: tuple[float, float, float]) -> tuple[int, int, str]:
    """The joint's start tag rewritten with the three attributes set (the others kept, in order)."""
    end = _tag_end(data, joint.start)
    closing = "/>" if data[end - 2 : end] == b"/>" else ">"
    attrs = {k: v for k, v in joint.attrs.items() if k not in ("damping", "frictionloss", "armature")}
    attrs.update(damping=_num(values[0]), frictionloss=_num(values[1]), armature=_num(values[2]))
    body = " ".join(f"{k}={quoteattr(str(v))}" for k, v in attrs.items())
    return joint.start, end, f"<joint {body}{closing}"


__all__ = ["IDENTIFIED_MJCF", "inertial_element", "joint_positions", "moving_bodies", "write_identified_mjcf"]
