"""The model Pinocchio built from an MJCF file against the file's text (pass 3 of
:mod:`armtrack.models.mjcf`).

:func:`honour` applies what Pinocchio's parser ignores or misreads (gravity, MuJoCo's
``limited`` rules, a slide's range under ``angle="degree"``, effort limits), :func:`verify`
compares the joints, their kinds and axes, damping, armature, friction loss and the written
body masses with :mod:`~armtrack.models.mjcf_values`' reading of the text, and
:func:`check_model` requires every moving body to have a positive mass and a finite, positive
semidefinite inertia that satisfies the triangle inequality.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from armtrack.errors import DynamicsLintError, ModelMismatchError, URDFParseError
from armtrack.models.mjcf_source import MjcfSource
from armtrack.models.mjcf_values import Classes, MjcfJoint, bodies

#: relative tolerance of the comparison of the built model with the text
_RTOL = 1e-9


def honour(model: pin.Model, joints: list[MjcfJoint], gravity: np.ndarray) -> None:
    """Apply to ``model`` what Pinocchio's parser ignores or misreads: gravity (3,) in m/s², and
    each joint's position and effort limits as the text means them (module docstring)."""
    model.gravity = pin.Motion(np.asarray(gravity, dtype=float), np.zeros(3))
    for ej in joints:
        if not model.existJointName(ej.name):
            continue  # verify() reports it
        joint = model.joints[model.getJointId(ej.name)]
        if joint.nq == 1:
            model.lowerPositionLimit[joint.idx_q] = ej.lower
            model.upperPositionLimit[joint.idx_q] = ej.upper
        if joint.nv == 1:
            model.effortLimit[joint.idx_v] = ej.effort


def expected_masses(source: MjcfSource, classes: Classes) -> dict[str, float]:
    """joint name → total mass (kg) of the rigid body it moves, where every body in it has an
    ``<inertial>`` (the mass is then written in the text)."""
    root, path = source.root, source.path
    from_geoms = any(c.get("inertiafromgeom") == "true" for c in root.findall("compiler"))
    joint_of: dict[str, str] = {}
    total: dict[str, float] = {}
    for info in bodies(root, classes, path):
        name = info.element.get("name", "")
        if info.joints:
            joint_of[name] = info.joints[0].get("name", "")
        owner = joint_of.get(name) if info.joints else joint_of.get(info.moved_by or "")
        if owner is None:
            continue
        inertial = info.element.find("inertial")
        if from_geoms or inertial is None:
            total[owner] = float("nan")  # the mass comes from geoms: not compared here
        else:
            total[owner] = total.get(owner, 0.0) + float(inertial.get("mass", "0"))
    return {k: v for k, v in total.items() if np.isfinite(v)}


def verify(model: pin.Model, joints: list[MjcfJoint], masses: dict[str, float], path: Path) -> None:
    """Raise :class:`~armtrack.errors.ModelMismatchError` unless the model has the text's joints,
    kinds, axes, damping, armature, friction loss and (where written) body masses."""
    built = [model.names[i] for i in range(1, model.njoints)]
    written = [j.name for j in joints]
    diffs: list[str] = []
    if sorted(built) != sorted(written):
        diffs.append(f"moving joints: the file has {written}, Pinocchio built {built}")
    for ej in joints if not diffs else ():
        diffs.extend(_joint_differences(model, ej, masses.get(ej.name)))
    if diffs:
        raise ModelMismatchError(
            f"{path}: the model Pinocchio built differs from the file ({len(diffs)} difference"
            f"{'s' if len(diffs) > 1 else ''}): {'; '.join(diffs[:8])}. Nothing was loaded; simplify the file "
            "(one plain number per value, no default classes for these attributes) so that both readers agree"
        )


def _joint_differences(model: pin.Model, ej: MjcfJoint, mass: float | None) -> list[str]:
    jid = model.getJointId(ej.name)
    joint = model.joints[jid]
    if joint.nq != 1 or joint.nv != 1:
        return [f"joint '{ej.name}': the file says {ej.kind}, Pinocchio built {joint.shortname()}"]
    data = joint.createData()
    joint.calc(data, np.zeros(1))
    motion = np.asarray(data.S, dtype=float).reshape(6, -1)[:, 0]
    moving, still = (motion[:3], motion[3:]) if ej.kind == "prismatic" else (motion[3:], motion[:3])
    out = []

    def differs(a: float, b: float) -> bool:
        return not abs(a - b) <= _RTOL * max(1.0, abs(a), abs(b))

    if np.abs(still).max() > _RTOL or any(differs(a, b) for a, b in zip(moving, ej.axis, strict=True)):
        out.append(f"joint '{ej.name}': {ej.kind} about {ej.axis.round(9).tolist()} in the file, Pinocchio built "
                   f"motion subspace {motion.round(9).tolist()}")  # fmt: skip
    iv = joint.idx_v
    for what, written, got in (("damping", ej.damping, model.damping[iv]), ("armature", ej.armature,
                               model.armature[iv]), ("frictionloss", ej.friction, model.friction[iv])):  # fmt: skip
        if differs(written, float(got)):
            out.append(f"joint '{ej.name}': {what} {written:g} in the file, Pinocchio built {float(got):g}")
    if mass is not None and differs(mass, model.inertias[jid].mass):
        out.append(f"body moved by joint '{ej.name}': mass {mass:g} kg in the file, Pinocchio built "
                   f"{model.inertias[jid].mass:g} kg")  # fmt: skip
    return out


def check_model(model: pin.Model, path: Path) -> None:
    """Masses, inertias and limits of the model Pinocchio built from ``path``."""
    for jid in range(1, model.njoints):
        name = model.names[jid]
        inertia = model.inertias[jid]
        body = np.asarray(inertia.inertia, dtype=float)
        if not (np.isfinite(inertia.mass) and np.all(np.isfinite(body))):
            raise DynamicsLintError(f"{path}: the body moved by joint '{name}' has a non-finite mass or inertia")
        if inertia.mass <= 0:
            raise DynamicsLintError(
                f"{path}: the body moved by joint '{name}' has mass {inertia.mass} kg, so the mass matrix would "
                "be singular; give it an <inertial> with its mass and inertia (or geoms with a density), or "
                "lock the joint"
            )
        eig = np.linalg.eigvalsh(0.5 * (body + body.T))
        if eig.min() < -1e-12 * max(1.0, float(np.abs(eig).max())):
            raise DynamicsLintError(
                f"{path}: the body moved by joint '{name}' has an inertia tensor that is not positive "
                f"semidefinite (eigenvalues {np.round(eig, 9).tolist()} kg·m²); check its <inertial>"
            )
        principal = np.sort(eig)
        if principal[0] + principal[1] < principal[2] * (1 - 1e-9) - 1e-12:
            raise DynamicsLintError(
                f"{path}: the body moved by joint '{name}' has principal moments {np.round(principal, 9).tolist()} "
                "kg·m², which violate the triangle inequality (A + B ≥ C) that every rigid body satisfies; "
                "check its <inertial>"
            )
        joint = model.joints[jid]
        lo, hi = model.lowerPositionLimit[joint.idx_q], model.upperPositionLimit[joint.idx_q]
        if lo > hi:
            raise URDFParseError(f"{path}: joint '{name}' has range [{lo}, {hi}] with lower > upper; swap them")


__all__ = ["check_model", "expected_masses", "honour", "verify"]
