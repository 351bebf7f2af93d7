"""Whether a reference stays inside the robot's joint limits, checked before any run: its
start, its positions and its speeds on a fine grid (the URDF's limits; each message names the
joint, the time, the values in the joint's units and the fix).

:mod:`armtrack.trajectories.spec` re-exports these names.
"""

from __future__ import annotations

import numpy as np

from armtrack.errors import ConfigError, TrajectoryError
from armtrack.robot import Robot
from armtrack.trajectories.base import Trajectory

#: spacing (s) of the grid on which :func:`check_position_limits` samples a trajectory
LIMIT_CHECK_DT = 1e-3


def check_position_limits(
    trajectory: Trajectory, robot: Robot, t0: float, t1: float, *, dt: float = LIMIT_CHECK_DT
) -> None:
    """Raise unless ``lower_j ≤ q_d,j(t) ≤ upper_j`` for every joint j on a grid of ``[t0, t1]``.

    The grid has spacing at most ``dt`` (s) and includes both ends; it is evaluated in chunks,
    so a long horizon does not need memory in proportion. Continuous joints have no limits.

    Raises:
        ConfigError: naming the first joint (in time) that leaves its limits, the time, the
            value and the limit crossed.
        TrajectoryError: the trajectory returns NaN or inf on the grid.
    """
    for ts, (q, _, _) in _on_grid(trajectory, t0, t1, dt):
        _position_violation(robot, ts, q)


def check_limits(trajectory: Trajectory, robot: Robot, t0: float, t1: float, *, dt: float = LIMIT_CHECK_DT) -> None:
    """:func:`check_position_limits` and :func:`check_velocity_limits` from one evaluation of the
    grid (positions first in each chunk); the same errors."""
    for ts, (q, v, _) in _on_grid(trajectory, t0, t1, dt):
        _position_violation(robot, ts, q)
        _velocity_violation(robot, ts, v)


def check_limits_at(robot: Robot, ts: np.ndarray, triple) -> None:
    """The checks of :func:`check_limits` on samples already evaluated: ``triple`` =
    ``(q_d, q̇_d, q̈_d)`` ``(T, nv)`` at the times ``ts`` ``(T,)`` (a run's own grid, when its
    spacing is at most :data:`LIMIT_CHECK_DT`). The same errors."""
    check_finite(ts, triple)
    _position_violation(robot, ts, triple[0])
    _velocity_violation(robot, ts, triple[1])


def check_start_inside_limits(robot: Robot, theta: np.ndarray, name: str, remedy: str) -> None:
    """Raise :class:`ConfigError` if the joint coordinates ``theta`` ``(nv,)`` of a starting
    configuration leave the position limits; the message names the joint, then ``remedy``."""
    lo, hi = robot.position_limits
    bad = np.flatnonzero((theta < lo - 1e-9) | (theta > hi + 1e-9))
    if bad.size:
        j = int(bad[0])
        u = robot.units.joint(j)
        raise ConfigError(
            f"{name}: joint '{robot.joint_names[j]}' starts at {theta[j]:.6g} {u}, outside its limits "
            f"[{lo[j]:.6g}, {hi[j]:.6g}] {u}; {remedy}{unset_limits_hint(robot, j)}"
        )


def _position_violation(robot: Robot, ts: np.ndarray, q: np.ndarray) -> None:
    """Raise :class:`ConfigError` at the first sample of ``q`` ``(T, nv)`` outside the limits."""
    lo, hi = robot.position_limits
    tol = 1e-9
    bad = (q < lo - tol) | (q > hi + tol)
    if not bad.any():
        return
    k, j = np.argwhere(bad)[0]
    value, u = q[k, j], robot.units.joint(int(j))
    side, limit = ("lower", lo[j]) if value < lo[j] else ("upper", hi[j])
    raise ConfigError(
        f"the reference trajectory leaves the position limits of joint '{robot.joint_names[j]}': "
        f"q_d = {value:.6g} {u} at t = {ts[k]:.4g} s, {side} limit {limit:.6g} {u} "
        f"(limits [{lo[j]:.6g}, {hi[j]:.6g}] {u}); change the trajectory's offset, amplitude or goal, "
        f"or shorten t_final{unset_limits_hint(robot, int(j))}"
    )


#: times evaluated at once by the limit checks (bounds their memory on long runs)
_CHUNK = 100_000


def _on_grid(trajectory: Trajectory, t0: float, t1: float, dt: float):
    """``(ts, (q_d, q̇_d, q̈_d))`` over a grid of ``[t0, t1]`` of spacing ≤ ``dt`` with both ends,
    in chunks of at most :data:`_CHUNK` times; every value is checked to be finite.

    Raises:
        TrajectoryError: the trajectory returns NaN or inf (the message names the time).
    """
    n = max(2, int(np.ceil((t1 - t0) / dt)) + 1)
    for start in range(0, n, _CHUNK):
        ts = t0 + (t1 - t0) * np.arange(start, min(n, start + _CHUNK)) / (n - 1)
        triple = trajectory.evaluate_many(ts)
        check_finite(ts, triple)
        yield ts, triple


def check_finite(ts: np.ndarray, triple) -> None:
    """Raise :class:`TrajectoryError` at the first NaN or inf of ``(q_d, q̇_d, q̈_d)`` at ``ts``."""
    for what, arr in zip(("q_d", "q̇_d", "q̈_d"), triple, strict=True):
        bad = ~np.isfinite(arr)
        if bad.any():
            k, j = np.argwhere(bad)[0]
            raise TrajectoryError(
                f"the reference trajectory returns {what}[{j}] = {arr[k, j]} at t = {ts[k]:.6g} s; "
                "a reference must be finite at every time of the run"
            )


def check_velocity_limits(
    trajectory: Trajectory, robot: Robot, t0: float, t1: float, *, dt: float = LIMIT_CHECK_DT
) -> None:
    """Raise unless ``|q̇_d,j(t)| ≤ v_max,j`` (the URDF's velocity limits) on a grid of ``[t0, t1]``.

    Joints whose URDF velocity limit is 0 or missing (often meaning "unset") are not checked.

    Raises:
        ConfigError: naming the first joint (in time) that exceeds its limit, the time and the values.
    """
    for ts, (_, v, _) in _on_grid(trajectory, t0, t1, dt):
        _velocity_violation(robot, ts, v)


def _velocity_violation(robot: Robot, ts: np.ndarray, v: np.ndarray) -> None:
    """Raise :class:`ConfigError` at the first sample of ``v`` ``(T, nv)`` above the URDF's limits."""
    vmax = robot.velocity_limits
    bad = (vmax > 0) & (np.abs(v) > vmax * (1 + 1e-9))
    if not bad.any():
        return
    k, j = np.argwhere(bad)[0]
    u = robot.units.joint(int(j), "velocity")
    raise ConfigError(
        f"the reference trajectory exceeds the velocity limit of joint '{robot.joint_names[j]}': "
        f"|q̇_d| = {abs(v[k, j]):.6g} {u} at t = {ts[k]:.4g} s > {vmax[j]:.6g} {u} (URDF); lower the "
        "trajectory's amplitude or frequency, or lengthen its duration"
    )


def unset_limits_hint(robot: Robot, j: int) -> str:
    """A hint for joint ``j`` whose URDF range is a single point (``lower == upper``, often
    ``0`` and ``0`` written as placeholders), else ``""``."""
    lo, hi = robot.position_limits
    if lo[j] != hi[j]:
        return ""
    return (
        f"; the URDF gives joint '{robot.joint_names[j]}' the range [{lo[j]:g}, {hi[j]:g}], which usually means "
        "its limits were left unset: write its real <limit lower=... upper=...> in the URDF, make it a continuous "
        "joint, or lock it"
    )


__all__ = [
    "LIMIT_CHECK_DT",
    "check_finite",
    "check_limits",
    "check_limits_at",
    "check_position_limits",
    "check_start_inside_limits",
    "check_velocity_limits",
    "unset_limits_hint",
]
