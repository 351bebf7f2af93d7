"""The robot's URDF compiled by MuJoCo for :class:`~armtrack.parts.plants.mujoco.MujocoPlant`.

The URDF is read as strictly as :meth:`Robot.from_urdf` read it
(:func:`~armtrack.models.urdf_source.read_urdf_source`); ``<visual>`` (and, without contacts,
``<collision>``) elements are removed, the remaining mesh paths are resolved by the same checked
rule as the viewer's (:func:`~armtrack.models.meshes.resolve_mesh`), and armtrack's ``<mujoco>``
block (:data:`COMPILER`) is written in. The spec (:class:`mujoco.MjSpec`) then has its
equality constraints dropped and its locked joints welded at their values before it is compiled.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from armtrack.errors import PlantMismatchError, URDFParseError
from armtrack.models.meshes import resolve_mesh
from armtrack.models.urdf_source import read_urdf_source
from armtrack.robot import Robot

try:  # the optional extra armtrack[mujoco]
    import mujoco
except ImportError:  # pragma: no cover - exercised only without the extra
    mujoco = None

#: the compiler settings written into the URDF's <mujoco> block (see the module docstring)
COMPILER = {
    "discardvisual": "true",
    "fusestatic": "false",
    "balanceinertia": "false",
    "inertiafromgeom": "false",
    "strippath": "false",
    "angle": "radian",
}


def compile_urdf(robot: Robot, *, contacts: bool, joint_limits: bool) -> mujoco.MjModel:
    """The URDF of ``robot`` compiled by MuJoCo with its locked joints welded (module docstring);
    a robot loaded from MJCF (:meth:`Robot.from_mjcf`) is its own MJCF file, compiled as it is."""
    source = robot.urdf_path if robot.urdf_path is not None else robot.mjcf_path
    try:
        if robot.urdf_path is not None:
            urdf = prepared_urdf(Path(robot.urdf_path), robot.package_dirs, keep_collision=contacts)
            spec = mujoco.MjSpec.from_string(urdf)
        else:
            spec = mujoco.MjSpec.from_file(str(source))
        for eq in list(spec.equalities):
            spec.delete(eq)
        for name, value in robot.locked.items():
            _weld(spec, name, value)
        if not contacts:
            spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
        if not joint_limits:
            for joint in spec.joints:
                joint.limited = mujoco.mjtLimited.mjLIMITED_FALSE
        return spec.compile()
    except ValueError as exc:
        raise URDFParseError(f"MuJoCo could not compile {source}: {exc}") from exc


def prepared_urdf(path: Path, package_dirs: Sequence[Path], *, keep_collision: bool) -> str:
    """The URDF text with visuals (and collisions) removed and armtrack's <mujoco> block."""
    root = read_urdf_source(path).root  # read as strictly as Robot.from_urdf read it
    for link in root.iter("link"):
        for tag in ("visual", *(() if keep_collision else ("collision",))):
            for element in link.findall(tag):
                link.remove(element)
    for element in list(root):
        if element.tag in ("transmission", "gazebo", "mujoco"):
            root.remove(element)
    if keep_collision:
        for mesh in root.iter("mesh"):
            mesh.set("filename", str(resolve_mesh(mesh.get("filename", ""), path, package_dirs)))
    block = ET.SubElement(root, "mujoco")
    ET.SubElement(block, "compiler", COMPILER)
    return ET.tostring(root, encoding="unicode")


def _weld(spec: mujoco.MjSpec, name: str, value: float) -> None:
    """Delete joint ``name`` and move its body to where the joint held at ``value`` puts it.

    Hinge about unit axis u at anchor p (body frame): the body frame becomes
    (pos + R (p − R_u(θ) p), quat ⊗ q_u(θ)); slide: pos + R u d.
    """
    joint = spec.joint(name)
    body = joint.parent
    axis = np.asarray(joint.axis, dtype=float) / np.linalg.norm(joint.axis)
    anchor = np.asarray(joint.pos, dtype=float)
    flat = np.zeros(9)
    mujoco.mju_quat2Mat(flat, np.asarray(body.quat, dtype=float))
    R = flat.reshape(3, 3)
    if joint.type == mujoco.mjtJoint.mjJNT_HINGE:
        qrot, Ru = np.zeros(4), np.zeros(9)
        mujoco.mju_axisAngle2Quat(qrot, axis, value)
        mujoco.mju_quat2Mat(Ru, qrot)
        body.pos = np.asarray(body.pos, dtype=float) + R @ (anchor - Ru.reshape(3, 3) @ anchor)
        quat = np.zeros(4)
        mujoco.mju_mulQuat(quat, np.asarray(body.quat, dtype=float), qrot)
        body.quat = quat
    elif joint.type == mujoco.mjtJoint.mjJNT_SLIDE:
        body.pos = np.asarray(body.pos, dtype=float) + R @ axis * value
    else:  # pragma: no cover - Robot refuses other joint types
        raise URDFParseError(f"locked joint '{name}' is neither a hinge nor a slide in MuJoCo's model")
    spec.delete(joint)


def joint_addresses(model: mujoco.MjModel, robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """qpos and dof addresses of the robot's joints, in the robot's order."""
    names = [model.joint(i).name for i in range(model.njnt)]
    if sorted(names) != sorted(robot.joint_names):
        raise PlantMismatchError(
            f"MuJoCo's model of {robot.urdf_path or robot.mjcf_path} has the joints {names}, Pinocchio's "
            f"{list(robot.joint_names)}; "
            "both must move the same joints"
        )
    ids = [names.index(n) for n in robot.joint_names]
    return np.array([model.jnt_qposadr[i] for i in ids]), np.array([model.jnt_dofadr[i] for i in ids])


__all__ = ["COMPILER", "compile_urdf", "joint_addresses", "prepared_urdf"]
