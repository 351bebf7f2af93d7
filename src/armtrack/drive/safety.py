"""Safety of a drive: what is refused before moving, what aborts a running motion, and how a
torque becomes a command the robot accepts.

Before moving (:func:`check_reference`, :func:`check_start`), on a 1 ms grid of the whole
reference: every joint keeps ``position_margin`` from its limits, every speed stays below
``velocity_fraction`` of the URDF limit, and the torque the reference needs on the model,
τ_d = M(q_d) q̈_d + C(q_d, q̇_d) q̇_d + G(q_d) (eq. 1), below ``torque_fraction`` of the effort
limit; the robot must stand within ``max_start_distance`` of q_d(0).

While moving (:class:`Monitor`, every sample): abort on ‖q − q_d‖ > ``max_tracking_error``,
a NaN/inf in the measurement or the torque, a joint torque held at its limit longer than
``max_saturation_time``, or more than ``max_missed_deadlines`` late samples in a row (a
period longer than 1.5 h between samples, or a step slower than h).

Command (:func:`shape_command`): τ clipped to the effort limits, gravity removed (the robot
adds its own), and the step from the previous command limited to ``max_delta_tau`` (N·m per
sample), as the robot itself would.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any

import numpy as np

from armtrack._validation import did_you_mean, integer, real
from armtrack.errors import ArmtrackError, ConfigError
from armtrack.robot import Robot
from armtrack.trajectories import Trajectory

#: spacing of the grid on which the reference is checked (s)
CHECK_DT = 1e-3


class SafetyError(ArmtrackError, ValueError):
    """A drive refused before moving: the reference or the start is outside the safe set."""


@dataclass(frozen=True)
class SafetyLimits:
    """The drive's safety settings (the ``[drive]`` table of an experiment file); conservative defaults.

    Attributes:
        position_margin: distance the reference keeps from every joint limit (rad).
        velocity_fraction: reference speed ≤ this × the URDF velocity limit.
        torque_fraction: reference torque τ_d ≤ this × the URDF effort limit.
        max_start_distance: largest |q_robot − q_d(0)| on any joint before the move to the start (rad).
        max_tracking_error: abort when ‖q − q_d‖₂ exceeds this (rad).
        max_saturation_time: abort when a joint's torque stays at its limit this long (s).
        max_missed_deadlines: abort after more late samples than this in a row.
        max_delta_tau: largest change of the commanded torque per sample (N·m).
        move_speed: franky's relative dynamics factor for the joint motion to the start (0, 1].
    """

    position_margin: float = 0.05
    velocity_fraction: float = 0.5
    torque_fraction: float = 0.5
    max_start_distance: float = 0.3
    max_tracking_error: float = 0.05
    max_saturation_time: float = 0.05
    max_missed_deadlines: int = 5
    max_delta_tau: float = 1.0
    move_speed: float = 0.1

    def __post_init__(self) -> None:
        for f in fields(self):
            name, value = f"[drive] {f.name}", getattr(self, f.name)
            whole = f.type in (int, "int")  # a count: 5.5 is refused, not cut to 5
            value = integer(value, name, minimum=0) if whole else real(value, name)
            object.__setattr__(self, f.name, int(value) if whole else float(value))
        if self.position_margin < 0 or self.max_missed_deadlines < 0:
            raise ConfigError("[drive] position_margin and max_missed_deadlines must be ≥ 0")
        for name in ("velocity_fraction", "torque_fraction", "move_speed"):
            if not 0 < getattr(self, name) <= 1:
                raise ConfigError(f"[drive] {name} must lie in (0, 1], got {getattr(self, name):g}")
        for name in ("max_start_distance", "max_tracking_error", "max_saturation_time", "max_delta_tau"):
            if not getattr(self, name) > 0:
                raise ConfigError(f"[drive] {name} must be positive, got {getattr(self, name):g}")

    @classmethod
    def from_table(cls, table: Mapping[str, Any]) -> SafetyLimits:
        """From the ``[drive]`` table; unknown keys are refused with the closest valid one."""
        names = [f.name for f in fields(cls)]
        for key in table:
            if key not in names:
                raise ConfigError(
                    f"[drive] unknown key '{key}'{did_you_mean(key, names)}; valid keys: {', '.join(names)}"
                )
        return cls(**table)

    def to_dict(self) -> dict[str, float]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def check_reference(robot: Robot, trajectory: Trajectory, t_final: float, limits: SafetyLimits) -> dict[str, float]:
    """Raise :class:`SafetyError` unless the reference stays in the safe set on [0, t_final].

    Returns the worst use of each limit (fractions: 1 means at the limit) for the log.
    """
    ts = np.linspace(0.0, t_final, max(2, math.ceil(t_final / CHECK_DT) + 1))
    th, v, a = trajectory.evaluate_many(ts)
    names = robot.joint_names
    lo, hi = robot.position_limits
    lo_s, hi_s = lo + limits.position_margin, hi - limits.position_margin
    bad = (th < lo_s) | (th > hi_s)
    if bad.any():
        k, j = np.argwhere(bad)[0]
        raise SafetyError(
            f"refused before moving: the reference brings joint '{names[j]}' to {th[k, j]:.4f} rad at "
            f"t = {ts[k]:.3f} s, within {limits.position_margin:g} rad of its limits [{lo[j]:.4f}, {hi[j]:.4f}] "
            "(position_margin); move the offset or lower the amplitude"
        )
    vmax = robot.velocity_limits
    use_v = np.abs(v) / np.where(vmax > 0, vmax, np.inf)
    if use_v.max() > limits.velocity_fraction:
        k, j = np.unravel_index(np.argmax(use_v), use_v.shape)
        raise SafetyError(
            f"refused before moving: the reference moves joint '{names[j]}' at {abs(v[k, j]):.4f} rad/s at "
            f"t = {ts[k]:.3f} s, above {limits.velocity_fraction:g} × its limit {vmax[j]:g} rad/s "
            "(velocity_fraction); lower the amplitude or the frequency"
        )
    effort = robot.effort_limits
    tau = np.array([robot.inverse_dynamics(robot.to_configuration(th[k]), v[k], a[k]) for k in range(len(ts))])
    use_t = np.abs(tau) / np.where(effort > 0, effort, np.inf)
    if use_t.max() > limits.torque_fraction:
        k, j = np.unravel_index(np.argmax(use_t), use_t.shape)
        raise SafetyError(
            f"refused before moving: the reference needs {tau[k, j]:.2f} N·m on joint '{names[j]}' at "
            f"t = {ts[k]:.3f} s, above {limits.torque_fraction:g} × its effort limit {effort[j]:g} N·m "
            "(torque_fraction); slow the reference down or lighten the load"
        )
    span = np.minimum(th - lo, hi - th)
    return {
        "min_distance_to_position_limit_rad": float(span.min()),
        "max_velocity_fraction": float(use_v.max()),
        "max_torque_fraction": float(use_t.max()),
    }


def check_start(robot: Robot, theta_robot: np.ndarray, theta_ref0: np.ndarray, limits: SafetyLimits) -> float:
    """Raise :class:`SafetyError` if the robot stands farther than ``max_start_distance`` from
    q_d(0) on any joint; return that largest distance (rad)."""
    d = np.abs(np.asarray(theta_robot, dtype=float) - theta_ref0)
    j = int(np.argmax(d))
    if d[j] > limits.max_start_distance:
        raise SafetyError(
            f"refused before moving: the robot stands {d[j]:.3f} rad from the reference's start on joint "
            f"'{robot.joint_names[j]}' (robot {theta_robot[j]:.4f}, q_d(0) {theta_ref0[j]:.4f} rad), more than "
            f"max_start_distance = {limits.max_start_distance:g} rad; jog the robot nearer or change the offset"
        )
    return float(d[j])


def check_sampled_loop(
    robot: Robot, controller, observer, trajectory: Trajectory, rate: float, t_final: float, allow_unstable: bool
) -> dict[str, Any]:
    """Raise :class:`SafetyError` if armtrack's sampled-loop check
    (:func:`~armtrack.simulation.stability.check_loop`: the one-period map of the loop on the
    model, linearised about the reference at 5 instants of [0, t_final]) predicts the loop
    unstable at ``rate`` (spectral radius ρ ≥ 1), unless ``allow_unstable``. The drive adds one
    sample of transport delay that the model's loop does not have, so ρ < 1 is necessary, not
    sufficient. Returns ρ, ρ at each instant, and the verdict."""
    from armtrack.simulation.stability import check_loop

    check = check_loop(robot, controller, observer, trajectory, rate, t_final=t_final, find_h_max=False)
    info = {"rho": check.rho, "times": list(check.times), "rho_per_time": list(check.rho_per_time),
            "stable": check.stable, "driven_unstable": bool(allow_unstable and not check.stable)}  # fmt: skip
    if not check.stable and not allow_unstable:
        bad = [f"{t:g}" for t, r in zip(check.times, check.rho_per_time, strict=True) if r >= 1.0]
        raise SafetyError(
            f"refused before moving: armtrack's sampled-loop check predicts the loop UNSTABLE at {rate:g} Hz "
            f"(the one-period map linearised about the reference has spectral radius ρ = {check.rho:.4g} ≥ 1 at "
            f"t = {', '.join(bad)} s); lower K1 or L_d (check with armtrack certify --rate {rate:g}), or pass "
            "--allow-unstable (allow_unstable=True) to drive it anyway, e.g. to test the abort conditions"
        )
    return info


def shape_command(
    tau: np.ndarray, gravity: np.ndarray, previous: np.ndarray, effort: np.ndarray, max_delta_tau: float
) -> tuple[np.ndarray, bool]:
    """The command the robot receives for a desired joint torque τ ``(nv,)`` (N·m).

        τ_sat = clip(τ, −τ_max, τ_max)
        u     = clip(τ_sat − G(q), u_prev − Δ, u_prev + Δ)       (the robot adds G itself)

    Returns ``(u, at_limit)``, ``at_limit`` true when some |τ_j| reached its effort limit."""
    at_limit = bool(np.any(np.abs(tau) >= effort))
    u = np.clip(np.clip(tau, -effort, effort) - gravity, previous - max_delta_tau, previous + max_delta_tau)
    return u, at_limit


class Monitor:
    """The per-sample abort conditions of a running drive (see the module docstring).

    ``deadlines=False`` counts late samples without aborting on them: for a simulated robot on
    its own clock (franky-sim in lockstep), which waits for a late step instead of missing it."""

    def __init__(self, limits: SafetyLimits, rate: float, *, deadlines: bool = True) -> None:
        self.limits, self.h, self.deadlines = limits, 1.0 / rate, deadlines
        self._max_sat = max(1, round(limits.max_saturation_time * rate))
        self.saturated_run = self.late_run = 0
        self.late_total = self.saturated_total = 0

    def check(self, q: np.ndarray, tau: np.ndarray, error_norm: float, period: float, latency: float, at_limit: bool):
        """The reason to abort at this sample (a sentence), or ``None`` to go on."""
        lim = self.limits
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(tau)) and math.isfinite(error_norm)):
            return "NaN or inf in the measured position or the torque"
        if error_norm > lim.max_tracking_error:
            return (
                f"tracking error ‖q − q_d‖ = {error_norm:.4f} rad above "
                f"max_tracking_error = {lim.max_tracking_error:g} rad"
            )
        self.saturated_run = self.saturated_run + 1 if at_limit else 0
        self.saturated_total += at_limit
        if self.saturated_run >= self._max_sat:
            return (
                f"a joint torque at its effort limit for {self.saturated_run * self.h * 1e3:.0f} ms "
                f"(max_saturation_time = {lim.max_saturation_time:g} s)"
            )
        late = period > 1.5 * self.h or latency > self.h
        self.late_run = self.late_run + 1 if late else 0
        self.late_total += late
        if self.deadlines and self.late_run > lim.max_missed_deadlines:
            return (
                f"{self.late_run} late samples in a row (last period {period * 1e3:.2f} ms, "
                f"step {latency * 1e6:.0f} µs; "
                f"max_missed_deadlines = {lim.max_missed_deadlines})"
            )
        return None
