"""The Franka adapter: armtrack's observer and controller in franky's 1 kHz torque loop.

Sequence of :func:`drive` (every check before the first motion):

1. read the robot's URDF (``robot.model_urdf``) and its flange load, save both as one URDF and
   load it as armtrack's model (:mod:`armtrack.drive.model`); compare M(q), and G(q) where the
   robot reports one, with the robot's own model at four postures;
2. check the reference and the start against the safety limits (:mod:`armtrack.drive.safety`);
   a dry run stops here;
3. move to q(0) with franky's own joint motion (``JointMotion``, slowed by ``move_speed``);
4. run a ``SimpleTorqueMotion`` whose callback feeds the measured q (only q) to the
   :class:`~armtrack.online.Tracker` and publishes u = τ (+ an optional friction feedforward
   from the reference, :class:`FrictionFeedforward`) − G(q), clipped and rate-limited
   (:func:`~armtrack.drive.safety.shape_command`); the robot adds gravity itself;
5. at t_final, on an abort condition, an error or Ctrl-C: hand over to franky's
   ``TorqueStopMotion`` (torque ramped into joint damping until the arm rests) and keep the log.

franky's ``SimpleTorqueMotion`` applies a published torque from the next control cycle on, so
the loop runs with one sample of transport delay that ``simulate`` does not have.
"""

from __future__ import annotations

import signal
import threading
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from armtrack.drive.model import Load, check_against_driver, check_postures, save_model
from armtrack.drive.safety import Monitor, SafetyLimits, check_reference, check_start, shape_command
from armtrack.errors import ArmtrackError, ConfigError
from armtrack.online import Tracker
from armtrack.robot import Robot
from armtrack.simulation.result import SimulationResult

#: franky's control period (s): libfranka's loop runs at 1 kHz
FRANKA_RATE = 1000.0
#: reference and buffers run this long past t_final, while the stop motion takes over (s)
TAIL = 0.5


class DriveError(ArmtrackError, RuntimeError):
    """The robot refused a command or the connection failed."""


def import_franky():
    """The ``franky`` module, or a clear error saying how to install it."""
    try:
        import franky
    except ImportError as exc:
        raise DriveError(f"armtrack drive needs franky-control ({exc}); pip install 'armtrack[franka]'") from exc
    return franky


def connect(host: str, *, realtime: bool = True):
    """A ``franky.Robot`` connected to ``host`` (realtime scheduling enforced unless ``realtime`` is false)."""
    franky = import_franky()
    config = franky.RealtimeConfig.Enforce if realtime else franky.RealtimeConfig.Ignore
    try:
        return franky.Robot(host, realtime_config=config)
    except Exception as exc:  # franky raises its own NetworkException, RealtimeException, …
        raise DriveError(f"could not connect to the robot at {host}: {type(exc).__name__}: {exc}") from exc


@dataclass
class DriveLog:
    """What a drive recorded: the tracker's result and, per sample, the robot's side of it.

    Attributes:
        result: the samples in :class:`SimulationResult` layout (``v`` = the robot's measured q̇,
            diagnostic only); times from the start of the torque motion (s).
        period: time since the previous sample in the robot's clock (s), ``(T,)``.
        step_latency: wall time of each tracker step (s), ``(T,)``.
        loop_latency: wall time of the whole callback (tracker step + command shaping) (s), ``(T,)``.
        command: the torque published, u = τ − G(q) after clipping and rate limiting (N·m), ``(T, nv)``.
        at_limit: whether some |τ_j| reached its effort limit, ``(T,)``.
        aborted: the reason the drive stopped early, or ``None``.
        info: checks, settings and counts, JSON-ready.
    """

    result: SimulationResult
    period: np.ndarray
    step_latency: np.ndarray
    loop_latency: np.ndarray
    command: np.ndarray
    at_limit: np.ndarray
    aborted: str | None
    info: dict[str, Any] = field(default_factory=dict)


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


class _TorqueLoop:
    """The callback of the torque motion; runs in franky's control thread."""

    def __init__(
        self,
        tracker: Tracker,
        robot: Robot,
        limits: SafetyLimits,
        t_final: float,
        motion,
        friction: FrictionFeedforward,
    ) -> None:
        self.tracker, self.limits, self.t_final, self.motion = tracker, limits, t_final, motion
        self.f_c, self.inv_eps = friction.vector(robot.nv), 1.0 / friction.velocity_scale
        self.use_friction = bool(np.any(self.f_c))
        self.model, self.data = robot.model, robot.model.createData()
        self.effort = robot.effort_limits
        self.monitor = Monitor(limits, tracker.rate)
        n, nv = tracker.capacity, robot.nv
        self.period, self.latency = np.full(n, np.nan), np.full(n, np.nan)
        self.command, self.at_limit = np.full((n, nv), np.nan), np.zeros(n, dtype=bool)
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
                tau = tau + self.f_c * np.tanh(self.tracker.reference.v * self.inv_eps)
            g = pin.computeGeneralizedGravity(self.model, self.data, q)
            u, at_limit = shape_command(tau, g, self.u, self.effort, self.limits.max_delta_tau)
            k = self.tracker.n - 1
            lat = time.perf_counter() - tick
            self.period[k], self.latency[k], self.command[k], self.at_limit[k] = dt.to_sec(), lat, u, at_limit
            reason = self.monitor.check(q, tau, self.tracker.error_norm, dt.to_sec() if k else 0.0, lat, at_limit)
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


def model_from_robot(handle, out_dir, *, overwrite: bool = False) -> tuple[Robot, dict[str, Any]]:
    """armtrack's :class:`Robot` from the connected robot's URDF and load (saved as
    ``robot.urdf`` in ``out_dir``), checked against the robot's own M(q) and G(q)."""
    state = handle.state
    load = Load(float(state.m_total), np.array(state.F_x_Ctotal, dtype=float), np.array(state.I_total, dtype=float))
    robot = save_model(handle.model_urdf, load, out_dir / "robot.urdf", overwrite=overwrite)
    if robot.nv != 7:
        raise ConfigError(f"the robot's URDF has {robot.nv} moving joints; a Franka arm has 7")
    model = handle.model
    I_tot, m_tot, c_tot = load.inertia, load.mass, load.com

    def mass(theta):
        return model.mass(theta, I_tot, m_tot, c_tot)

    def gravity(theta):
        return model.gravity(theta, m_tot, c_tot)

    start = np.array(state.q, dtype=float)
    check = check_against_driver(robot, mass, gravity, check_postures(robot, start))
    return robot, {"load": {"mass": m_tot, "com": c_tot.tolist(), "inertia": I_tot.tolist()}, "model_check": check}


def drive(
    handle,
    exp,
    robot: Robot,
    limits: SafetyLimits,
    *,
    friction: FrictionFeedforward = FrictionFeedforward(),
    dry_run: bool = False,
    log=print,
) -> DriveLog | None:
    """Check, move to the start and track ``exp.trajectory`` on the connected robot ``handle``.

    ``exp`` is an :class:`~armtrack.experiment.Experiment` on ``robot`` (sampled at 1 kHz);
    ``friction`` an optional feedforward from the reference (off by default).
    Returns ``None`` after a dry run, else the :class:`DriveLog` (also when aborted).

    Raises:
        SafetyError: the reference or the start is outside the safe set (nothing moved).
        DriveError: the robot refused the joint motion or the connection failed.
    """
    franky = import_franky()
    if exp.rate != FRANKA_RATE:
        raise ConfigError(f"[simulation] rate = {exp.rate:g} Hz: a Franka torque loop runs at {FRANKA_RATE:g} Hz")
    if np.any(exp.initial_state().v):
        raise ConfigError("[initial_state] v0 must be zero on a robot: the drive starts from rest")
    checks = check_reference(robot, exp.trajectory, exp.t_final + TAIL, limits)
    target = robot.to_coordinates(exp.initial_state().q)
    here = np.array(handle.state.q, dtype=float)
    distance = check_start(robot, here, target, limits)
    log(
        f"checks passed: reference uses ≤ {checks['max_velocity_fraction']:.0%} of the velocity and "
        f"≤ {checks['max_torque_fraction']:.0%} of the torque limits; start {distance:.3f} rad away"
    )
    if dry_run:
        return None
    parts = exp.parts()  # the experiment's [controller] and [observer], built by the registry
    tracker = Tracker(robot, exp.trajectory, parts["controller"], parts["observer"], FRANKA_RATE,
                      duration=exp.t_final + TAIL)  # fmt: skip
    try:
        handle.recover_from_errors()
        handle.move(franky.JointMotion(target.tolist(), relative_dynamics_factor=limits.move_speed))
    except Exception as exc:
        raise DriveError(f"the move to the start was refused: {type(exc).__name__}: {exc}") from exc
    log(f"at the start (|Δq| ≤ {np.abs(np.array(handle.state.q) - target).max():.1e} rad); torque control on")
    motion = franky.SimpleTorqueMotion(max_delta_tau=limits.max_delta_tau)
    loop = _TorqueLoop(tracker, robot, limits, exp.t_final, motion, friction)
    motion.register_callback(loop)
    interrupted = None
    sigints: list[int] = []
    previous = _catch_sigint(handle, sigints)
    try:
        handle.move(motion, asynchronous=True)
        while not (loop.finished or loop.abort or sigints):
            time.sleep(0.01)  # franky's join_motion may hold the interpreter lock while it waits
            if handle.join_motion(timeout=0.0):
                interrupted = "aborted: the robot ended the torque motion before t_final"
                break
    except KeyboardInterrupt:  # pragma: no cover - only when the handler could not be installed
        sigints.append(signal.SIGINT)
    except Exception as exc:
        interrupted = f"aborted: the robot stopped the motion: {type(exc).__name__}: {exc}"
    finally:
        if sigints:
            interrupted = "aborted: interrupted (Ctrl-C)"
        loop.abort = loop.abort or interrupted
        stop_error = _stop(handle, franky, limits)
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    if stop_error and not loop.finished:
        loop.abort = f"{loop.abort} ({stop_error})"
    return _log(tracker, loop, exp, checks, distance)


def _catch_sigint(handle, sigints: list[int]):
    """Turn Ctrl-C into a stop request for the main loop (the first) and an immediate
    ``robot.stop()`` (a second one); returns the previous handler, or ``None`` off the main thread."""
    if threading.current_thread() is not threading.main_thread():
        return None

    def on_sigint(signum, frame) -> None:
        sigints.append(signum)
        if len(sigints) > 1:
            handle.stop()

    return signal.signal(signal.SIGINT, on_sigint)


def _stop(handle, franky, limits: SafetyLimits) -> str | None:
    """Hand over to franky's graceful torque stop and wait (up to 5 s) until the arm rests.

    Returns the error the motion ended with, if any (the arm is stopped by then)."""
    try:
        if handle.poll_motion():
            handle.move(franky.TorqueStopMotion(max_delta_tau=limits.max_delta_tau), asynchronous=True)
        handle.join_motion(timeout=5.0)
    except Exception as exc:  # the motion already ended with an error: nothing left to stop
        return f"{type(exc).__name__}: {exc}"
    return None


def _log(tracker: Tracker, loop: _TorqueLoop, exp, checks, distance) -> DriveLog:
    res = tracker.result({"driver": "franky"}).window(0.0, exp.t_final) if tracker.n else None
    keep = 0 if res is None else len(res.t)
    info = {
        "aborted": loop.abort,
        "friction_feedforward": {"coulomb": loop.f_c.tolist(), "velocity_scale": 1.0 / loop.inv_eps},
        "reference_checks": checks,
        "start_distance_rad": distance,
        "late_samples": loop.monitor.late_total,
        "samples_at_torque_limit": loop.monitor.saturated_total,
        "skipped_samples": tracker.skipped,
        "step_latency_us": tracker.latency_stats(),
        "loop_latency_us": _stats(loop.latency[:keep]),
    }
    step = tracker.latency[:keep] if tracker.n else np.empty(0)
    return DriveLog(res, loop.period[:keep], step, loop.latency[:keep], loop.command[:keep], loop.at_limit[:keep],
                    loop.abort, info)  # fmt: skip


def _stats(x: np.ndarray) -> dict[str, float]:
    x = x[np.isfinite(x)] * 1e6
    if x.size == 0:
        return {"samples": 0}
    p50, p99 = np.percentile(x, [50, 99])
    return {"samples": int(x.size), "p50_us": float(p50), "p99_us": float(p99), "max_us": float(x.max())}
