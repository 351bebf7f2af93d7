"""The torque loop's callback (:class:`TorqueLoop`, run in franky's control thread at 1 kHz),
the optional friction feedforward it adds (:class:`FrictionFeedforward`) and what a drive
recorded (:class:`DriveLog`).

Each sample: the measured q (only q) goes to the :class:`~armtrack.online.Tracker`, its torque
τ (+ the feedforward) becomes the published command u = τ − G(q), clipped and rate-limited
(:func:`~armtrack.drive.safety.shape_command`; the robot adds gravity itself), and the
:class:`~armtrack.drive.safety.Monitor` may abort; an abort or an exception publishes zero
torque and leaves the reason for the main thread.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from armtrack.drive.safety import Monitor, SafetyLimits, shape_command
from armtrack.errors import ConfigError
from armtrack.models.friction import FrictionModel
from armtrack.online import Tracker
from armtrack.robot import Robot
from armtrack.simulation.result import SimulationResult


@dataclass
class DriveLog:
    """What a drive recorded: the tracker's result and, per sample, the robot's side of it.

    Attributes:
        result: the samples in :class:`SimulationResult` layout (``v`` = the robot's measured q̇,
            diagnostic only); times from the start of the torque motion (s). ``None`` when the
            drive stopped before its first sample.
        period: time since the previous sample in the robot's clock (s), ``(T,)``.
        step_latency: wall time of each tracker step (s), ``(T,)``.
        loop_latency: wall time of the whole callback (tracker step + command shaping) (s), ``(T,)``.
        command: the torque published, u = τ − G(q) after clipping and rate limiting (N·m), ``(T, nv)``.
        at_limit: whether some |τ_j| reached its effort limit, ``(T,)``.
        aborted: the reason the drive stopped early, or ``None``.
        info: checks, settings and counts, JSON-ready.
        joint_names: the robot's joints (the columns, also when no sample was taken).
        joint_torque: the joint torque the robot reports (``tau_J``) at each sample (N·m),
            ``(T, nv)``; NaN where none was recorded.
    """

    result: SimulationResult | None
    period: np.ndarray
    step_latency: np.ndarray
    loop_latency: np.ndarray
    command: np.ndarray
    at_limit: np.ndarray
    aborted: str | None
    info: dict[str, Any] = field(default_factory=dict)
    joint_names: tuple[str, ...] = ()
    joint_torque: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.joint_torque is None:
            self.joint_torque = np.full(np.shape(self.command), np.nan)


@dataclass(frozen=True)
class FrictionFeedforward:
    """Coulomb friction compensation from the reference (never from a measured velocity):

        τ_f,j = f_c,j · tanh(q̇_d,j / ε)          f_c ``(nv,)`` in N·m, ε in rad/s

    added to the controller's torque. Zero (off) by default; the ``[drive]`` keys
    ``friction_feedforward`` (one value per joint) and ``friction_velocity_scale``."""

    coulomb: tuple[float, ...] = ()
    velocity_scale: float = 0.01

    def __post_init__(self) -> None:
        c = np.asarray(self.coulomb, dtype=float)
        if c.ndim != 1 or not np.all(np.isfinite(c)) or np.any(c < 0):
            raise ConfigError(
                f"[drive] friction_feedforward: expected non-negative numbers (N·m), got {self.coulomb!r}"
            )
        if not (np.isfinite(self.velocity_scale) and self.velocity_scale > 0):
            raise ConfigError(f"[drive] friction_velocity_scale must be positive (rad/s), got {self.velocity_scale!r}")

    def vector(self, nv: int) -> np.ndarray:
        """f_c ``(nv,)`` (zeros when off)."""
        if not self.coulomb:
            return np.zeros(nv)
        if len(self.coulomb) != nv:
            raise ConfigError(
                f"[drive] friction_feedforward needs {nv} values (one per joint), got {len(self.coulomb)}"
            )
        return np.array(self.coulomb, dtype=float)

    def model(self, nv: int) -> FrictionModel:
        """The law f_c tanh(q̇_d / ε) as a :class:`~armtrack.models.friction.FrictionModel` (no damping)."""
        return FrictionModel((0.0,) * nv, tuple(self.vector(nv).tolist()), self.velocity_scale)


class TorqueLoop:
    """The callback of the torque motion; runs in franky's control thread. ``deadlines=False``:
    late samples are counted, never an abort (a simulator on its own clock waits for them)."""

    def __init__(
        self,
        tracker: Tracker,
        robot: Robot,
        limits: SafetyLimits,
        t_final: float,
        motion,
        friction: FrictionModel | FrictionFeedforward,
        deadlines: bool = True,
    ) -> None:
        self.tracker, self.limits, self.t_final, self.motion = tracker, limits, t_final, motion
        if isinstance(friction, FrictionFeedforward):
            friction = friction.model(robot.nv)
        friction.check_size(robot.nv, f"robot '{robot.name}'")
        self.friction, self.use_friction = friction, not friction.is_zero
        self.model, self.data = robot.model, robot.model.createData()
        self.effort = robot.effort_limits
        self.monitor = Monitor(limits, tracker.rate, deadlines=deadlines)
        n, nv = tracker.capacity, robot.nv
        self.period, self.latency = np.full(n, np.nan), np.full(n, np.nan)
        self.command, self.at_limit = np.full((n, nv), np.nan), np.zeros(n, dtype=bool)
        self.joint_torque = np.full((n, nv), np.nan)
        self.u = np.zeros(nv)
        self.zero = np.zeros(nv)
        self.started = self.finished = False
        self.abort: str | None = None

    def __call__(self, state, dt, rel_time, abs_time, signal) -> None:
        tick = time.perf_counter()
        try:
            if self.abort is not None or self.finished:
                self.motion.set_torque(self.zero if self.abort else self.u)
                return
            t, q = rel_time.to_sec(), state.q
            if not self.started:
                self.tracker.start(t, q)
                self.started = True
            tau = self.tracker.step(t, q, state.dq)
            if self.use_friction:
                ref = self.tracker.reference
                tau = tau + self.friction.torque(ref.v, ref.a)
            g = pin.computeGeneralizedGravity(self.model, self.data, q)
            u, at_limit = shape_command(tau, g, self.u, self.effort, self.limits.max_delta_tau)
            k = self.tracker.n - 1
            lat = time.perf_counter() - tick
            self.period[k], self.latency[k], self.command[k], self.at_limit[k] = dt.to_sec(), lat, u, at_limit
            self.joint_torque[k] = state.tau_J
            reason = self.monitor.check(q, tau, self.tracker.error_norm, dt.to_sec() if k else 0.0, lat, at_limit)
            reason = reason or self.tracker.alarm()  # a contact the controller detected: stop, zero torque
            if reason is not None:
                self.abort = f"aborted at t = {t - self.tracker.t0:.3f} s: {reason}"
                self.motion.set_torque(self.zero)
                return
            self.u = u
            self.motion.set_torque(u)
            if t - self.tracker.t0 >= self.t_final:
                self.finished = True
        except BaseException as exc:  # anything raised here would be lost in franky's thread
            self.abort = f"aborted: {type(exc).__name__}: {exc}"
            self.motion.set_torque(self.zero)


__all__ = ["DriveLog", "FrictionFeedforward", "TorqueLoop"]
