"""The joints of a model as armtrack reads them (kind, indices) and the model with scaled
inertias that a controller may believe (model mismatch).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from armtrack.errors import DynamicsLintError, ShapeError


@dataclass(frozen=True)
class Joint:
    """A moving joint of the (reduced) model.

    ``kind`` is ``"revolute"``, ``"continuous"`` (unbounded revolute, two configuration
    entries ``(cos θ, sin θ)``) or ``"prismatic"``; ``idx_q``/``idx_v`` index the
    configuration and velocity vectors.
    """

    name: str
    kind: str
    idx_q: int
    nq: int
    idx_v: int


def joint_kind(joint: pin.JointModel) -> str:
    """``"revolute"``, ``"continuous"``, ``"prismatic"``, or ``"other"`` (not a single-axis joint)."""
    short = joint.shortname()
    if joint.nv != 1:
        return "other"
    if joint.nq == 2:
        return "continuous"
    return "prismatic" if ("JointModelP" in short or "Prismatic" in short) else "revolute"


def scaled_inertia_model(
    base: pin.Model, scale: float | Sequence[float], joint_names: Sequence[str]
) -> tuple[pin.Model, np.ndarray]:
    """A copy of ``base`` whose body masses and rotational inertias are multiplied by ``scale``
    (one factor, or one per joint ``(njoints − 1,)``; centres of mass kept), and the factors."""
    n_bodies = base.njoints - 1
    try:
        factors = np.broadcast_to(np.asarray(scale, dtype=float), (n_bodies,))
    except (TypeError, ValueError) as exc:
        raise ShapeError(
            f"with_scaled_inertia: scale must be one number or {n_bodies} numbers (one per joint "
            f"{list(joint_names)}), got {scale!r}"
        ) from exc
    if not np.all(np.isfinite(factors)) or np.any(factors <= 0):
        raise DynamicsLintError(f"with_scaled_inertia: scales must be finite and > 0, got {scale!r}")
    model = base.copy()
    for i, f in enumerate(factors, start=1):
        body = model.inertias[i]
        model.inertias[i] = pin.Inertia(body.mass * f, body.lever.copy(), body.inertia * f)
    return model, factors
