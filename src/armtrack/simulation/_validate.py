"""What :func:`~armtrack.simulation.simulate` checks before any work: argument types, sizes,
joint limits, the reference's values, and the cost of a stiff continuous run.

Every refusal here is immediate (arithmetic, or a few evaluations of the reference and the
closed loop's right-hand side), so a run that could not fit or would not end is refused
before an array is allocated or a step is taken.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from typing import cast

import numpy as np

import armtrack._validation as _validation
from armtrack.errors import ConfigError, TrajectoryError
from armtrack.parts.controllers import Controller
from armtrack.parts.observers import Observer
from armtrack.parts.sensors.encoder import Encoder
from armtrack.robot import Robot
from armtrack.simulation.settings import SimulationSettings
from armtrack.trajectories import Trajectory
from armtrack.trajectories.spec import LIMIT_CHECK_DT, check_finite, check_limits_at, check_start_inside_limits
from armtrack.trajectories.spec import check_limits as check_reference_limits

#: memory (bytes) a single run may use for its recorded samples and reference grid
MEMORY_LIMIT = 4 * 2**30
#: RK4 steps of the plant one call may take, over all its runs (t_final · rate · substeps · N):
#: at a few µs each (an ABA of a 7-joint arm is about 1 µs, four per step), hours of computing
MAX_PLANT_STEPS = 2e9
#: default spacing (s) of the recorded samples in continuous mode
CONTINUOUS_OUTPUT_DT = 1e-3
#: DOP853 is stable for h·|λ| ≤ 6.39 on the negative real axis (from its Butcher tableau)
DOP853_STABILITY = 6.39
#: right-hand-side evaluations per DOP853 step (12 stages, the last reused)
DOP853_EVALS = 12
#: a continuous run whose stability alone needs more steps than this is warned about
STIFF_STEPS = 1e5


class StiffLoopWarning(UserWarning):
    """The closed loop is so stiff that the continuous-mode solver needs tiny steps."""


def check_arguments(
    robot: object,
    trajectory: object,
    controller: object,
    observer: object,
    sensor: object,
    settings: SimulationSettings,
) -> None:
    """Check the types of ``simulate()``'s parts (its settings were checked when they were
    built) and the run's size.

    Raises:
        ConfigError: naming the argument, what was received and what was expected; or a run
            whose samples would not fit in :data:`MEMORY_LIMIT` (with the limit and the
            ``t_final``/``output_dt``/``rate`` that would fit).
    """
    _instance(robot, Robot, "robot", "a Robot (Robot.from_urdf, Robot.from_example, Robot.paper_arm)")
    _instance(trajectory, Trajectory, "trajectory", "a Trajectory (armtrack.trajectories)")
    if controller is not None:
        _instance(controller, Controller, "controller", "a Controller (e.g. BacksteppingController) or None")
    if observer is not None:
        _instance(observer, Observer, "observer", "an Observer (e.g. LinearVelocityObserver) or None")
    if sensor is not None:
        _instance(sensor, Encoder, "sensor", "an Encoder (armtrack.Encoder) or None")
    s = settings
    check_size(cast(Robot, robot), s.mode, s.t_final, s.rate, s.output_dt)


def check_stages(mode: str, sensor: object, actuator: object) -> None:
    """Refuse stages that act per sample in continuous mode (a sensor; an actuator's delay or
    rate limit: continuous mode models the saturation only)."""
    if mode != "continuous":
        return
    if sensor is not None:
        raise ConfigError("a sensor models sampled encoders: use mode='sampled' with sensor=")
    if actuator is not None and (actuator.delay or actuator.rate_limit is not None):  # type: ignore[attr-defined]
        raise ConfigError(
            "an actuator delay or rate limit acts per sample: use mode='sampled' (continuous mode "
            "models the saturation only)"
        )


def check_size(robot: Robot, mode: str, t_final: float, rate: float, output_dt: float | None) -> None:
    """Refuse a run whose recorded samples (and, in sampled mode, reference grid) would need
    more than :data:`MEMORY_LIMIT` bytes, before anything is allocated.

    Estimate per recorded row, continuous mode: 9 series of ``nv`` floats kept as small numpy
    arrays until the end (≈ 9 (16 nv + 120) bytes). Sampled mode: per period, the reference
    (q_d, q̇_d, q̈_d) and its configuration form (≈ 48 nv + 8 nq + 120 bytes), plus 5 series
    of ``nv`` floats per recorded row.

    Raises:
        ConfigError: with the estimate, the limit and the settings that would fit.
    """
    nv, nq = robot.nv, robot.nq
    if mode == "continuous":
        dt = CONTINUOUS_OUTPUT_DT if output_dt is None else output_dt
        rows = t_final / dt + 1
        per_row = 9 * (16 * nv + 120)
        need = rows * per_row
        if need <= MEMORY_LIMIT:
            return
        fits = MEMORY_LIMIT / per_row - 1
        raise ConfigError(
            f"t_final = {t_final:g} s recorded every {dt:g} s is {rows:.3g} samples, about {_size(need)}; "
            f"the limit is {_size(MEMORY_LIMIT)} ({fits:.3g} samples of this {nv}-joint robot): record "
            f"less often (output_dt ≥ {t_final / fits:.3g} s) or shorten the run (t_final ≤ {fits * dt:.3g} s)"
        )
    steps = t_final * rate
    every = 1.0 if output_dt is None else max(1.0, round(output_dt * rate))
    per_step = 48 * nv + 8 * nq + 120 + 40 * nv / every
    need = (steps + 1) * per_step
    if need <= MEMORY_LIMIT:
        return
    fits = MEMORY_LIMIT / per_step - 1
    raise ConfigError(
        f"t_final = {t_final:g} s at {rate:g} Hz is {steps:.3g} sample periods, about {_size(need)}; the limit is "
        f"{_size(MEMORY_LIMIT)} ({fits:.3g} periods of this {nv}-joint robot): lower the rate "
        f"(rate ≤ {fits / t_final:.3g} Hz) or shorten the run (t_final ≤ {fits / rate:.3g} s)"
    )


def check_stage_sizes(
    robot: Robot,
    t_final: float,
    rate: float,
    *,
    substeps: object = 1,
    sensor: object = None,
    actuator: object = None,
    n_runs: int = 1,
    what: str = "the run",
) -> None:
    """Refuse, before anything is allocated, a sampled run (``n_runs`` of them in a batch) whose
    delays or substeps cannot fit:

    * a sensor or actuator delay d (samples) longer than the run's n = t_final · rate periods
      (its delayed samples would never arrive), or whose delay lines, N · d · nv floats, would
      need more than :data:`MEMORY_LIMIT` bytes (the compiled path allocates them up front);
    * more than :data:`MAX_PLANT_STEPS` RK4 steps of the plant, N · n · substeps.

    Raises:
        ConfigError: with the size asked, the limit and the largest setting that fits.
    """
    n_steps = max(1, round(t_final * rate))
    for stage in (sensor, actuator):
        delay = getattr(stage, "delay", 0) or 0
        if not delay:
            continue
        name = f"{type(stage).__name__}(delay={delay})"
        if delay > n_steps:
            raise ConfigError(
                f"{name}: a delay of {delay:.4g} samples ({delay / rate:.4g} s at {rate:g} Hz) is longer than "
                f"{what} ({n_steps} sample periods, t_final = {t_final:g} s), so its delayed samples would never "
                f"arrive; a delay of at most {n_steps} samples fits (or lengthen t_final)"
            )
        need = n_runs * delay * robot.nv * 8.0
        if need > MEMORY_LIMIT:
            fits = int(MEMORY_LIMIT // (n_runs * robot.nv * 8))
            raise ConfigError(
                f"{name}: {n_runs} delay line(s) of {delay} samples × {robot.nv} joints need about {_size(need)}; "
                f"the limit is {_size(MEMORY_LIMIT)}: a delay of at most {fits} samples fits (or fewer runs)"
            )
    steps = n_runs * n_steps * int(substeps)  # type: ignore[call-overload]
    if steps > MAX_PLANT_STEPS:
        fits = int(MAX_PLANT_STEPS // (n_runs * n_steps))
        runs = "" if n_runs == 1 else f"{n_runs} runs × "
        raise ConfigError(
            f"substeps = {substeps}: {runs}{n_steps} periods × {substeps} RK4 steps of the plant is {steps:.3g} "
            f"steps, more than the {MAX_PLANT_STEPS:.0e} one call may take (hours of computing): at most "
            f"substeps = {max(fits, 0)} fit"
            + ("" if fits >= 1 else " (fewer runs, a shorter t_final or a lower rate then)")
        )


def check_start(
    robot: Robot, trajectory: Trajectory, q0: np.ndarray, settings: SimulationSettings
) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]] | None:
    """The checks that need the initial state: the reference's shape and values, the joint
    limits (unless ``settings.check_limits`` is false). (Continuous mode's stiffness warning,
    :func:`warn_if_stiff`, is given the loop's own right-hand side by the mode itself.)

    In sampled mode the reference is evaluated once on the run's own times t_k = k h, checked
    there (finite everywhere; the limits when h is at most the limit check's spacing) and
    returned as ``(ts, (θ_d, q̇_d, q̈_d))`` for the run (None in continuous mode).

    Raises:
        TrajectoryError: the reference returns arrays of the wrong shape, or NaN/inf.
        ConfigError: q0 outside the joint position limits, or the reference leaving the
            position or velocity limits on [0, t_final] (``check_limits=True``).
    """
    t_final, check_limits = settings.t_final, settings.check_limits
    check_reference(trajectory, robot.nv, t_final)
    samples: tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]] | None = None
    h = math.inf  # continuous mode: no sample period
    if settings.mode == "sampled":
        h, n_steps, _ = settings.grid
        ts = np.arange(n_steps + 1) * h
        q_d, v_d, a_d = trajectory.evaluate_many(ts)
        samples = ts, (np.asarray(q_d, dtype=float), np.asarray(v_d, dtype=float), np.asarray(a_d, dtype=float))
        if not check_limits or h > LIMIT_CHECK_DT:
            check_finite(*samples)
    if check_limits:
        check_start_inside_limits(
            robot, robot.to_coordinates(q0), "q0",
            "choose q0 inside the limits, or pass check_limits=False to simulate outside them on purpose",
        )  # fmt: skip
        try:
            if samples is not None and h <= LIMIT_CHECK_DT:
                check_limits_at(robot, *samples)  # on the run's own samples: one evaluation
            else:
                check_reference_limits(trajectory, robot, 0.0, t_final)
        except ConfigError as exc:
            raise ConfigError(f"{exc}; or pass check_limits=False to simulate outside them on purpose") from None
    return samples


def check_reference(trajectory: Trajectory, nv: int, t_final: float, probes: int = 101) -> None:
    """Evaluate the reference at ``probes`` times of [0, t_final] (one at a time, then all at
    once) and refuse arrays of a shape other than ``(nv,)`` / ``(T, nv)``, or NaN/inf.

    Raises:
        TrajectoryError: naming the method, the quantity, the shape or time.
    """
    ts = np.linspace(0.0, t_final, probes)
    names = ("q_d", "q̇_d", "q̈_d")
    for t in (ts[0], ts[probes // 2], ts[-1]):
        _triple(lambda t=t: trajectory.evaluate(float(t)), f"evaluate({t:g})", names, (nv,), t)
    many = _triple(lambda: trajectory.evaluate_many(ts), f"evaluate_many(<{probes} times>)", names, (probes, nv), 0.0)
    check_finite(ts, many)


def warn_if_stiff(
    f: Callable[[np.ndarray], np.ndarray], y0: np.ndarray, t_final: float, *, stacklevel: int = 3
) -> None:
    """Warn once (:class:`StiffLoopWarning`) if the continuous loop is too stiff for DOP853.

    ``f(y)`` is the loop's right-hand side at t = 0 (plant eq. 1 with its friction, damping and
    armature, τ of eq. 14 after the actuator's saturation, the observer's eq. 15), ``y0`` the
    initial state. It is linearised by central differences; with ρ the largest modulus of the
    eigenvalues of ∂f/∂y (1/s), stability alone caps DOP853's step at h ≈ 6.39/ρ, so the run
    takes at least t_final ρ / 6.39 steps of 12 evaluations each. The wall time is estimated
    from the evaluations the linearisation itself timed.
    """
    tick = time.perf_counter()
    n = y0.size
    jac = np.empty((n, n))
    for i in range(n):
        eps = 1e-6 * max(1.0, abs(y0[i]))
        dy = np.zeros(n)
        dy[i] = eps
        jac[:, i] = (f(y0 + dy) - f(y0 - dy)) / (2 * eps)
    per_eval = (time.perf_counter() - tick) / (2 * n)
    if not np.all(np.isfinite(jac)):
        return  # a singular start: the run itself reports it
    rho = float(np.max(np.abs(np.linalg.eigvals(jac))))
    steps = t_final * rho / DOP853_STABILITY
    if steps <= STIFF_STEPS:
        return
    seconds = steps * DOP853_EVALS * per_eval
    warnings.warn(
        f"the closed loop is stiff: its fastest mode is {rho:.3g} 1/s, so the continuous-mode solver needs "
        f"steps of at most {DOP853_STABILITY / rho:.2g} s, at least {steps:.2g} steps for t_final = {t_final:g} s "
        f"(about {_duration(seconds)} on this machine). Lower the gains (K1, L_d), or use mode='sampled' "
        "at a rate above the fastest mode",
        StiffLoopWarning,
        stacklevel=stacklevel + 1,
    )


# ---------------------------------------------------------------------- helpers
def _triple(call: Callable, what: str, names, shape: tuple[int, ...], t: float) -> tuple[np.ndarray, ...]:
    """``call()`` as three float arrays of ``shape``, or a :class:`TrajectoryError`."""
    got = call()
    if not isinstance(got, (tuple, list)) or len(got) != 3:
        raise TrajectoryError(
            f"the reference trajectory's {what} must return three arrays (q_d, q̇_d, q̈_d), got "
            f"{type(got).__name__} {_validation.short(got)}"
        )
    out = []
    for name, x in zip(names, got, strict=True):
        try:
            arr = np.asarray(x, dtype=float)
        except (TypeError, ValueError):
            raise TrajectoryError(f"the reference trajectory's {what} returned a non-numeric {name}") from None
        if arr.shape != shape:
            raise TrajectoryError(
                f"the reference trajectory's {what} returned {name} of shape {arr.shape}, expected {shape} "
                f"(one value per joint, the robot has {shape[-1]}); check the trajectory's n and its formulas"
            )
        out.append(arr)
    return tuple(out)


def _instance(x: object, kind: type, name: str, expected: str) -> None:
    if not isinstance(x, kind):
        raise ConfigError(f"{name} must be {expected}, got {type(x).__name__} {_validation.short(x)}")


def _size(n_bytes: float) -> str:
    for unit, scale in (("PiB", 2**50), ("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if n_bytes >= scale:
            return f"{n_bytes / scale:.3g} {unit}"
    return f"{n_bytes / 2**10:.3g} KiB"


def _duration(seconds: float) -> str:
    if seconds >= 3600:
        return f"{seconds / 3600:.2g} h"
    return f"{seconds / 60:.2g} min" if seconds >= 60 else f"{seconds:.2g} s"
