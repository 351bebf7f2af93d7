"""A robot file's model reduced to the joints armtrack moves: joints locked at given values (in
their limits), ``<mimic>`` couplings honoured only by locking both joints consistently, and the
SRDF's reference posture read and kept for the joints that remain.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

import armtrack._validation as _validation
from armtrack.errors import (
    ArmtrackFileNotFoundError,
    ConfigError,
    NonFiniteError,
    UnknownNameError,
    UnsupportedRobotError,
    URDFParseError,
)
from armtrack.models._capture import captured_stderr
from armtrack.models.urdf_source import read_urdf_source, vector

#: joints to lock: names (held at their neutral value) or name → value (rad or m)
LockedJoints = Sequence[str] | Mapping[str, float]


def kept_entries(full: pin.Model, model: pin.Model, q_full: np.ndarray) -> np.ndarray:
    """The entries of a configuration of ``full`` ``(full.nq,)`` for the joints of the reduced
    ``model``, in its order: a configuration ``(model.nq,)``."""
    kept = [full.joints[full.getJointId(model.names[i])] for i in range(1, model.njoints)]
    return np.concatenate([q_full[j.idx_q : j.idx_q + j.nq] for j in kept])


def reference_from_srdf(model: pin.Model, srdf: str | Path | None) -> np.ndarray | None:
    """The SRDF's ``default`` (or first) ``group_state`` as a configuration of ``model``, or None.

    The SRDF must be well-formed (no DTD), and every ``<joint name value>`` of its group states
    must name a joint of the model and hold a plain number; anything else is an error."""
    if srdf is None:
        return None
    srdf = Path(srdf).expanduser()
    if not srdf.is_file():
        raise ArmtrackFileNotFoundError(f"SRDF file not found: {srdf}")
    source = read_urdf_source(srdf)
    names = set(model.names)
    for state in source.root.iter("group_state"):
        for joint in state.iter("joint"):
            where = f"SRDF {srdf}: <group_state name='{state.get('name')}'> joint '{joint.get('name')}'"
            if joint.get("name") not in names:
                raise URDFParseError(f"{where} is not a joint of the URDF; valid names: {list(model.names)[1:]}")
            vector(joint, "value", srdf, where, size=len(joint.get("value", "").split()))
    with captured_stderr() as messages:
        try:
            pin.loadReferenceConfigurationsFromXML(model, source.text, False)
            error = None
        except (RuntimeError, ValueError) as exc:
            error = exc
    if error is not None:
        raise URDFParseError(f"SRDF {srdf} could not be read: {' | '.join(messages[:3]) or error}") from None
    refs = {e.key(): np.array(e.data(), dtype=float) for e in model.referenceConfigurations}
    if not refs:
        return None
    key = "default" if "default" in refs else sorted(refs)[0]
    return refs[key]


def check_mimic(mimics: Mapping[str, tuple[str, float, float]], locked: Mapping[str, float], path: Path) -> None:
    """A ``<mimic>`` joint (q = multiplier · q_leader + offset) is honoured only by locking it and its
    leader at values that satisfy the coupling; Pinocchio's parser would make it independent."""
    for joint, (leader, multiplier, offset) in mimics.items():
        if joint not in locked or leader not in locked:
            raise UnsupportedRobotError(
                f"{path.name}: joint '{joint}' mimics joint '{leader}' (q = {multiplier:g}·q_{leader} + {offset:g}); "
                "armtrack does not simulate coupled joints, and Pinocchio would make it an independent joint. "
                f"Lock both (locked_joints=['{joint}', '{leader}'], CLI: --lock {joint} --lock {leader})"
            )
        want = multiplier * locked[leader] + offset
        if abs(locked[joint] - want) > 1e-9 * max(1.0, abs(want)):
            raise UnsupportedRobotError(
                f"{path.name}: joint '{joint}' mimics '{leader}' (q = {multiplier:g}·q_{leader} + {offset:g}), "
                "so locked "
                f"at {leader}={locked[leader]:g} it must be held at {want:g}, not {locked[joint]:g}"
            )


def reduce_model(
    full: pin.Model, locked_joints: LockedJoints, path: Path
) -> tuple[pin.Model, dict[str, float], np.ndarray | None]:
    """Lock joints (hold them at a value) and return the reduced model."""
    if not locked_joints:
        return full, {}, None
    values: Mapping[str, Any] = _validation.locked_joints(locked_joints)  # one name, names, or name -> value
    moving = [full.names[i] for i in range(1, full.njoints)]
    q_full = pin.neutral(full)
    ids = []
    for jname, value in values.items():
        if jname not in moving:
            raise UnknownNameError(
                f"cannot lock joint '{jname}' of {path.name}: no such moving joint; valid names: {moving}"
            )
        jid = full.getJointId(jname)
        joint = full.joints[jid]
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ConfigError(
                f"locked joint '{jname}': value {value!r} is not a number; give the angle (rad) or "
                "position (m) to hold it at"
            ) from None
        if not np.isfinite(value):
            raise NonFiniteError(f"locked joint '{jname}': value {value} is not finite")
        lo, hi = full.lowerPositionLimit[joint.idx_q], full.upperPositionLimit[joint.idx_q]
        if joint.nq == 1 and lo < hi and not lo - 1e-12 <= value <= hi + 1e-12:
            raise ConfigError(
                f"locked joint '{jname}': value {value:g} is outside its limits [{lo:g}, {hi:g}] in {path.name}; "
                f"give a value inside them (e.g. {jname}={0.5 * (lo + hi):g})"
            )
        if joint.nq == 2:
            q_full[joint.idx_q : joint.idx_q + 2] = (np.cos(value), np.sin(value))
        else:
            q_full[joint.idx_q] = value
        ids.append(jid)
    if len(ids) == len(moving):
        raise UnsupportedRobotError(f"{path.name}: locking {sorted(values)} leaves no joint to control")
    try:
        reduced = pin.buildReducedModel(full, ids, q_full)
    except ValueError as exc:  # e.g. a joint and a link of the same name
        raise UnsupportedRobotError(
            f"{path.name}: Pinocchio cannot lock {sorted(values)}: {exc}; a joint to lock must not share its "
            "name with a link: rename one in a copy of the URDF, or keep that joint moving"
        ) from None
    return reduced, {k: float(v) for k, v in values.items()}, q_full
