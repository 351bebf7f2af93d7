"""The mass of a payload from a disturbance observer's residual at rest (docs/derivations.md,
section 5.1): the weight of a mass m at a point of a frame, which the controller's model does
not know, is the residual r = m J_c(q)ᵀ g₀ once q̇ = q̂̇ = 0 has held long enough for r to settle.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

import armtrack._validation as _validation
from armtrack.errors import ConfigError
from armtrack.robot import Robot


def payload_mass(
    robot: Robot, frame: str, q: np.ndarray, residual: np.ndarray, *, point: np.ndarray | None = None
) -> float:
    """The mass m (kg) of a payload at ``point`` ``(3,)`` (m, in the frame ``frame``; default its
    origin) that explains the residual r ``(nv,)`` (N·m) measured at rest at q ``(nq,)``:

        r = m a,   a = J_c(q)ᵀ g₀,   m̂ = aᵀ r / aᵀ a

    with J_c ``(3, nv)`` the point's translational Jacobian in the world frame and g₀ the
    model's gravity (m/s²); the payload's weight m g₀ acts at the point, the controller's model
    does not know it (docs/derivations.md, section 5.1). ``residual`` may also be ``(k, nv)``
    at k postures ``q`` ``(k, nq)``: one least-squares fit over all.

    Raises:
        ConfigError: an unknown frame (with the closest names), or postures where gravity
            exerts no torque through the point (aᵀ a = 0).
    """
    from armtrack._validation import did_you_mean

    model = robot.model
    if not model.existFrame(frame):
        names = [f.name for f in model.frames]
        raise ConfigError(f"payload_mass: no frame '{frame}' in robot '{robot.name}'{did_you_mean(frame, names)}")
    fid = model.getFrameId(frame)
    data = model.createData()
    c = np.zeros(3) if point is None else _validation.vector(point, 3, "point")
    qs, rs = np.atleast_2d(q), np.atleast_2d(residual)
    a_all = []
    for qk in qs:
        J = pin.computeFrameJacobian(model, data, qk, fid, pin.LOCAL_WORLD_ALIGNED)
        arm = data.oMf[fid].rotation @ c
        J_c = J[:3] - pin.skew(arm) @ J[3:]
        a_all.append(J_c.T @ model.gravity.linear)
    a = np.concatenate(a_all)
    aa = float(a @ a)
    if aa == 0.0:
        raise ConfigError(f"payload_mass: gravity exerts no torque through frame '{frame}' at these postures")
    return float(a @ rs.reshape(-1) / aa)


__all__ = ["payload_mass"]
