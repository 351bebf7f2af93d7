"""The Franka adapter: armtrack's observer and controller in franky's 1 kHz torque loop.

Sequence of :func:`drive` (every check before the first motion):

1. read the robot's URDF (``robot.model_urdf``) and its flange load, save both as one URDF and
   load it as armtrack's model (:mod:`armtrack.drive.model`); compare M(q), and G(q) where the
   robot reports one, with the robot's own model at four postures;
2. check the reference and the start against the safety limits, and the gains with armtrack's
   sampled-loop check (refused when ρ ≥ 1 unless ``allow_unstable``) (:func:`prepare`,
   :mod:`armtrack.drive.safety`); a dry run stops here;
3. move to q(0) with franky's own joint motion (``JointMotion``, slowed by ``move_speed``);
   from here on nothing is raised (:func:`execute`): whatever ends the drive is in the log;
4. run a ``SimpleTorqueMotion`` whose callback feeds the measured q (only q) to the
   :class:`~armtrack.online.Tracker` and publishes u = τ (+ an optional friction feedforward
   from the reference, :class:`FrictionFeedforward`) − G(q), clipped and rate-limited
   (:func:`~armtrack.drive.safety.shape_command`); the robot adds gravity itself;
5. at t_final, on an abort condition, an error, Ctrl-C or SIGTERM: hand over to franky's
   ``TorqueStopMotion`` (torque ramped into joint damping until the arm rests; during the move
   to the start, ``JointStopMotion``) and keep the log. A second signal stops the robot at once.

franky's ``SimpleTorqueMotion`` applies a published torque from the next control cycle on, so
the loop runs with one sample of transport delay that ``simulate`` does not have.
"""

from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from armtrack.drive.loop import DriveLog, FrictionFeedforward, TorqueLoop
from armtrack.drive.model import Load, check_against_driver, check_postures, save_model
from armtrack.drive.safety import (
    SafetyLimits,
    check_reference,
    check_sampled_loop,
    check_start,
)
from armtrack.errors import ArmtrackError, ConfigError
from armtrack.models.friction import FrictionModel
from armtrack.online import Tracker
from armtrack.robot import Robot

#: franky's control period (s): libfranka's loop runs at 1 kHz
FRANKA_RATE = 1000.0
#: reference and buffers run this long past t_final, while the stop motion takes over (s)
TAIL = 0.5
#: longest wall-clock wait for a stop motion to end (s): franky's stop motions end by themselves
#: within 2 s of the robot's time; this bounds the wait for a robot that stopped answering, and
#: leaves a simulator slowed down by a busy machine (lockstep clock) the time it needs
STOP_WAIT = 60.0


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


@dataclass
class DrivePlan:
    """What :func:`prepare` checked and built; :func:`execute` moves the robot with it.

    Attributes:
        exp, robot, limits: the experiment, armtrack's model of the arm, the safety limits.
        tracker: the observer and controller to step (its buffers cover t_final + :data:`TAIL`).
        friction: the friction fed forward from the reference (b, f_c, ε; zero when off).
        target: q_d(0) in joint coordinates ``(nv,)`` (rad): where the joint motion goes first.
        checks: the reference's use of the limits; ``distance``: the start's distance (rad).
        stability: armtrack's sampled-loop check of the gains at the drive's rate.
    """

    exp: Any
    robot: Robot
    limits: SafetyLimits
    tracker: Tracker
    friction: FrictionModel
    target: np.ndarray
    checks: dict[str, float]
    distance: float
    stability: dict[str, Any]


def prepare(
    handle,
    exp,
    robot: Robot,
    limits: SafetyLimits,
    *,
    friction: FrictionModel | FrictionFeedforward | None = None,
    allow_unstable: bool = False,
    log=print,
) -> DrivePlan:
    """Every check of a drive, on the connected robot ``handle``, before anything moves.

    Raises:
        ConfigError: rate not 1 kHz, v0 not zero, a friction feedforward without one value per joint.
        SafetyError: the reference, the start or the sampled loop (ρ ≥ 1, unless ``allow_unstable``)
            is outside the safe set.
    """
    if exp.rate != FRANKA_RATE:
        raise ConfigError(f"[simulation] rate = {exp.rate:g} Hz: a Franka torque loop runs at {FRANKA_RATE:g} Hz")
    if np.any(exp.initial_state().v):
        raise ConfigError("[initial_state] v0 must be zero on a robot: the drive starts from rest")
    if isinstance(friction, FrictionFeedforward):
        friction = friction.model(robot.nv)  # one value per joint, or off
    if friction is None:
        friction = exp.model_friction if exp.model_friction is not None else FrictionModel.zero(robot.nv)
    friction.check_size(robot.nv, f"robot '{robot.name}'")
    checks = check_reference(robot, exp.trajectory, exp.t_final + TAIL, limits)
    target = robot.to_coordinates(exp.initial_state().q)
    distance = check_start(robot, np.array(handle.state.q, dtype=float), target, limits)
    # the experiment's [controller] and [observer], built by the registry on the controller's model
    # (the robot's URDF, or an identified one: [model], --model); the drive feeds friction forward itself
    model = exp.controller_model
    parts = exp.parts(friction_feedforward=False)
    ctrl, obs = parts["controller"], parts["observer"]
    stability = check_sampled_loop(model, ctrl, obs, exp.trajectory, FRANKA_RATE, exp.t_final, allow_unstable)
    tracker = Tracker(model, exp.trajectory, ctrl, obs, FRANKA_RATE, duration=exp.t_final + TAIL)
    log(
        f"checks passed: reference uses ≤ {checks['max_velocity_fraction']:.0%} of the velocity and "
        f"≤ {checks['max_torque_fraction']:.0%} of the torque limits; start {distance:.3f} rad away; "
        f"sampled loop ρ = {stability['rho']:.4g}" + (" (UNSTABLE, driven as --allow-unstable asks)"
                                                      if not stability["stable"] else "")
    )  # fmt: skip
    return DrivePlan(exp, robot, limits, tracker, friction, target, checks, distance, stability)


def drive(
    handle,
    exp,
    robot: Robot,
    limits: SafetyLimits,
    *,
    friction: FrictionModel | FrictionFeedforward | None = None,
    dry_run: bool = False,
    allow_unstable: bool = False,
    log=print,
    deadlines: bool = True,
) -> DriveLog | None:
    """Check (:func:`prepare`), move to the start and track ``exp.trajectory`` (:func:`execute`).

    ``exp`` is an :class:`~armtrack.experiment.Experiment` on ``robot`` (sampled at 1 kHz); its
    controller model (``exp.controller_model``: ``robot``, or an identified model) runs the
    controller and observer; ``friction`` is fed forward from the reference (default
    ``exp.model_friction``, else none). ``deadlines`` as for :func:`execute`.
    Returns ``None`` after a dry run, else the :class:`DriveLog` (also when aborted).

    Raises:
        SafetyError, ConfigError: a check of :func:`prepare` failed (nothing moved).
    """
    with scheduling_kept():
        plan = prepare(handle, exp, robot, limits, friction=friction, allow_unstable=allow_unstable, log=log)
        return None if dry_run else execute(handle, plan, log=log, deadlines=deadlines)


#: the signals a drive stops on, and how its log names them
STOP_SIGNALS: dict[int, str] = {signal.SIGINT: "Ctrl-C", signal.SIGTERM: "SIGTERM"}


def execute(handle, plan: DrivePlan, *, log=print, deadlines: bool = True) -> DriveLog:
    """Move to q_d(0), then run the torque loop until t_final, an abort condition, an error,
    Ctrl-C or SIGTERM; hand over to the robot's stop motion; return the log.

    ``deadlines=False`` counts late samples without aborting on them: for a simulator on its
    own (lockstep) clock, which waits for a late step instead of missing it.

    From the first motion command on nothing is raised: whatever ends the drive is in
    :attr:`DriveLog.aborted` (and ``info["signal"]``), so that the caller always writes the log.
    """
    franky = import_franky()
    received: list[int] = []
    previous = _catch_signals(handle, received)
    loop = TorqueLoop(plan.tracker, plan.robot, plan.limits, plan.exp.t_final, None, plan.friction, deadlines)
    try:
        loop.abort = _move_to_start(handle, franky, plan, received, log)
        if loop.abort is None:
            log(f"at the start (|Δq| ≤ {np.abs(np.array(handle.state.q) - plan.target).max():.1e} rad); "
                "torque control on")  # fmt: skip
            _track(handle, franky, loop, plan.limits, received)
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    log_ = _log(plan.tracker, loop, plan.exp, plan.checks, plan.distance)
    log_.info["signal"] = signal.Signals(received[0]).name if received else None
    log_.info["sampled_loop"] = plan.stability
    return log_


@contextlib.contextmanager
def scheduling_kept() -> Iterator[None]:
    """Give the calling thread its scheduling policy back when the block ends (Linux).

    libfranka raises the threads it runs on to SCHED_FIFO 99 where it may (as root, even with
    RealtimeConfig.Ignore); an in-process drive runs on the caller's thread, which would then
    keep that priority, and so would every process it starts, starving the machine."""
    saved = (os.sched_getscheduler(0), os.sched_getparam(0)) if sys.platform.startswith("linux") else None
    try:
        yield
    finally:
        if saved is not None and (os.sched_getscheduler(0), os.sched_getparam(0)) != saved:
            os.sched_setscheduler(0, *saved)


def _move_to_start(handle, franky, plan: DrivePlan, received: list[int], log) -> str | None:
    """Franky's joint motion to the start, watched for signals; the reason it did not arrive, or None."""
    try:
        handle.recover_from_errors()
        handle.move(franky.JointMotion(plan.target.tolist(), relative_dynamics_factor=plan.limits.move_speed),
                    asynchronous=True)  # fmt: skip
        while not received:
            time.sleep(0.01)  # franky's join_motion may hold the interpreter lock while it waits
            if handle.join_motion(timeout=0.0):
                return None
    except Exception as exc:  # franky's own exceptions: a reflex, the network, a refused command
        return f"aborted: the move to the start failed: {type(exc).__name__}: {exc} (the robot may have moved)"
    try:  # a signal: the joint motion's own graceful stop
        handle.move(franky.JointStopMotion(), asynchronous=True)
        handle.join_motion(timeout=STOP_WAIT)
    except Exception:
        handle.stop()
    return f"aborted: interrupted ({STOP_SIGNALS[received[0]]}) during the move to the start"


def _track(handle, franky, loop: TorqueLoop, limits: SafetyLimits, received: list[int]) -> None:
    """The torque motion with ``loop`` as its callback until it finishes or must stop; then the stop motion."""
    motion = franky.SimpleTorqueMotion(max_delta_tau=limits.max_delta_tau)
    loop.motion = motion
    motion.register_callback(loop)
    interrupted = None
    try:
        handle.move(motion, asynchronous=True)
        while not (loop.finished or loop.abort or received):
            time.sleep(0.01)  # franky's join_motion may hold the interpreter lock while it waits
            if handle.join_motion(timeout=0.0):
                interrupted = "aborted: the robot ended the torque motion before t_final"
                break
    except KeyboardInterrupt:  # pragma: no cover - only when the handler could not be installed
        received.append(signal.SIGINT)
    except Exception as exc:
        interrupted = f"aborted: the robot stopped the motion: {type(exc).__name__}: {exc}"
    finally:
        if received:
            interrupted = f"aborted: interrupted ({STOP_SIGNALS[received[0]]})"
        loop.abort = loop.abort or interrupted
        stop_error = _stop(handle, franky, limits)
    if stop_error and not loop.finished:
        loop.abort = f"{loop.abort} ({stop_error})"


def _catch_signals(handle, received: list[int]) -> dict[int, Any]:
    """Turn Ctrl-C and SIGTERM into a stop request for the main loop (the first) and an
    immediate ``robot.stop()`` (a second one); returns the previous handlers (none off the main thread)."""
    if threading.current_thread() is not threading.main_thread():
        return {}

    def on_signal(signum, frame) -> None:
        received.append(signum)
        if len(received) > 1:
            handle.stop()

    return {signum: signal.signal(signum, on_signal) for signum in STOP_SIGNALS}


def _stop(handle, franky, limits: SafetyLimits) -> str | None:
    """Hand over to franky's graceful torque stop and wait (up to :data:`STOP_WAIT`) until the arm rests.

    Returns the error the motion ended with, if any (the arm is stopped by then)."""
    try:
        if handle.poll_motion():
            handle.move(franky.TorqueStopMotion(max_delta_tau=limits.max_delta_tau), asynchronous=True)
        handle.join_motion(timeout=STOP_WAIT)
    except Exception as exc:  # the motion already ended with an error: nothing left to stop
        return f"{type(exc).__name__}: {exc}"
    return None


def _log(tracker: Tracker, loop: TorqueLoop, exp, checks, distance) -> DriveLog:
    res = tracker.result({"driver": "franky"}).window(0.0, exp.t_final) if tracker.n else None
    keep = 0 if res is None else len(res.t)
    info = {
        "aborted": loop.abort,
        "friction_feedforward": loop.friction.to_dict(),
        "controller_model": exp.controller_model.name,
        "armature": exp.controller_model.model.armature.tolist(),
        "reference_checks": checks,
        "start_distance_rad": distance,
        "late_samples": loop.monitor.late_total,
        "late_samples_abort": loop.monitor.deadlines,
        "samples_at_torque_limit": loop.monitor.saturated_total,
        "skipped_samples": tracker.skipped,
        "step_latency_us": tracker.latency_stats(),
        "loop_latency_us": _stats(loop.latency[:keep]),
    }
    step = tracker.latency[:keep] if tracker.n else np.empty(0)
    return DriveLog(res, loop.period[:keep], step, loop.latency[:keep], loop.command[:keep], loop.at_limit[:keep],
                    loop.abort, info, tracker.robot.joint_names, loop.joint_torque[:keep])  # fmt: skip


def _stats(x: np.ndarray) -> dict[str, float]:
    x = x[np.isfinite(x)] * 1e6
    if x.size == 0:
        return {"samples": 0}
    p50, p99 = np.percentile(x, [50, 99])
    return {"samples": int(x.size), "p50_us": float(p50), "p99_us": float(p99), "max_us": float(x.max())}
