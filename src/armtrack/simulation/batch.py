"""N sampled closed loops in lockstep: the loop of :mod:`armtrack.simulation.loop` on one
:class:`~armtrack.simulation.period.Period` of the parts' batch forms.

Every run is the loop of :func:`armtrack.simulate` in ``mode="sampled"``: at each sample
tₖ = k h the sample period (sensor → observer → controller → actuator → plant, τ held). By
default the parts are the paper's pair, per run

    q̂̇ₖ = q̇_d,k + L_d (qₖ ⊖ q̂ₖ)                                          (15)
    τₖ  = M q̈_d,k + C(qₖ, q̂̇ₖ) q̇_r,k + G − z1,k − K1 (q̂̇ₖ − q̇_r,k)          (14)
    q̂ₖ₊₁ = q̂ₖ ⊕ h q̂̇ₖ   (forward Euler; or the observer's exact rule)
    (q, q̇)ₖ₊₁ = RK4 of q̈ = ABA(q, q̇, τₖ) with τ held over [tₖ, tₖ₊₁)

and their batch forms do the N runs together: the model part of (14) in the controller's RNEA
form by ``pinocchio.rneaInParallel``
(:meth:`~armtrack.parts.controllers.BacksteppingController.start_batch`), the four ABA calls of RK4
by ``pinocchio.abaInParallel`` (:meth:`~armtrack.parts.plants.PinocchioPlant.start_batch`), the rest
numpy on ``(N, nv)`` arrays. Any other controller, observer or plant runs too: its batch form,
or one run at a time if it has none.

States are held in joint coordinates θ (one unwrapped angle per continuous joint); the
configuration q given to Pinocchio is built from θ (``(cos θ, sin θ)`` for continuous joints),
and differences of continuous joints are wrapped to [−π, π).

A run that diverges (a speed above ``velocity_bound``, a position beyond 1000 times it, or
NaN/inf — the tests of :func:`armtrack.simulate`) is frozen: its samples stop there, its time
is reported, and the other runs go on without it.
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from armtrack.errors import ConfigError
from armtrack.gains import GainSet
from armtrack.io import progress as _progress
from armtrack.parts.actuators.actuator import Actuator
from armtrack.parts.controllers import Controller
from armtrack.parts.controllers.backstepping import check_property3
from armtrack.parts.observers import Observer
from armtrack.parts.plants import PinocchioPlant, Plant
from armtrack.parts.sensors.encoder import Encoder
from armtrack.robot import Robot
from armtrack.simulation import native
from armtrack.simulation._validate import check_stage_sizes
from armtrack.simulation.batch_result import BatchResult
from armtrack.simulation.batch_runs import GainsArg, Runs
from armtrack.simulation.lockstep import Lockstep, ThreadChooser
from armtrack.simulation.period import Period
from armtrack.simulation.settings import BatchSettings
from armtrack.trajectories import Trajectory

#: recording buffers larger than this (bytes) are refused; choose a coarser ``output_dt``
MAX_RECORD_BYTES = 4 * 2**30
#: by default, one thread per this many runs (up to the number of cores)
RUNS_PER_THREAD = 32
#: per-run references larger than this (bytes) keep a batch on the Python path (which
#: evaluates them in chunks); the compiled path needs them whole
MAX_COMPILED_REF_BYTES = 2**29


def simulate_batch(
    robot: Robot,
    trajectory: Trajectory | None = None,
    *,
    settings: BatchSettings | None = None,
    q0s: object = None,
    v0s: object = None,
    q_hat0s: object = None,
    gains: GainsArg = None,
    trajectories: Sequence[Trajectory] | None = None,
    controllers: Controller | Sequence[Controller] | None = None,
    observers: Observer | Sequence[Observer] | None = None,
    plant: Plant | None = None,
    sensor: Encoder | None = None,
    actuator: Actuator | None = None,
    **options: Any,
) -> BatchResult:
    """Simulate N sampled closed loops of ``robot`` in lockstep; run i equals
    ``simulate(robot, trajectory_i, controller_i, observer_i, mode="sampled", ...)`` to round-off
    (1e-10 over 10 s). N is the common length of the per-run arguments given (1 if none is).

    Args:
        robot: plant and controller model.
        trajectory: reference shared by all runs (joint coordinates, ``robot.nv`` of them).
        settings: how the runs go, a :class:`~armtrack.simulation.BatchSettings` (default: 10 s
            at 1 kHz; every field documented there).
        q0s, v0s, q_hat0s: per-run initial state, ``(N, nv)`` joint coordinates (or ``(N, nq)``
            configurations for q0s/q_hat0s); defaults as :func:`armtrack.simulation.initial_state`.
        gains: Λ1, K1, L_d of the default pair (eqs. 14, 15): ``None`` (the paper's), one
            :class:`GainSet`, a mapping ``{"Lambda1": …, "K1": …, "L_d": …}`` or a tuple for every
            run; per run a list of N :class:`GainSet` or triples, or an array ``(N, 3, nv)``
            (diagonals) or ``(N, 3, nv, nv)``. K1 may be ``"mdiag:s"``: s·diag(M(q0)), each run's q0.
        trajectories: one reference per run (instead of ``trajectory``), e.g. a parameter sweep.
        controllers, observers: instead of ``gains``: one part for all runs or one per run, of
            any kind (those with a batch form run vectorised, the others one run at a time).
        plant: the arm driven (default ``PinocchioPlant.ideal(robot)``).
        sensor, actuator: stages as in :func:`armtrack.simulate`, the same for every run (each
            run's encoder noise from its own generator seeded with ``sensor.seed``).
        **options: fields of the settings, over ``settings``: ``t_final`` (s), ``rate`` (Hz),
            ``output_dt`` (s), ``substeps``, ``discretization``, ``velocity_bound`` (rad/s),
            ``num_threads``, ``progress``.

    Returns:
        The :class:`BatchResult`; ``result.run(i)`` is run i as a ``SimulationResult``.

    Raises:
        ConditionError: the Coriolis matrix is not in Christoffel form (Property 3), which the
            RNEA form of eq. (14) needs (use :func:`armtrack.simulate` with ``form="matrix"``).
        ConfigError, ShapeError, GainError, ArgumentError: bad settings, gains or initial states
            (the message names the run), or an unknown keyword.
    """
    s = BatchSettings.of(settings, **options)

    def check_sizes(n_runs: int, n_references: int) -> None:  # before the N runs are built
        _check_recording(robot, s, n_runs, n_references)
        check_stage_sizes(robot, s.t_final, s.rate, substeps=s.substeps, sensor=sensor, actuator=actuator,
                          n_runs=n_runs)  # fmt: skip

    runs = Runs.build(
        robot, s.discretization, trajectory, trajectories, q0s, v0s, q_hat0s, gains, controllers, observers,
        check_sizes,
    )  # fmt: skip
    plant = PinocchioPlant.ideal(robot) if plant is None else plant
    plant.check_step(s.grid[0], s.substeps, runs.states[0].q)
    return _run(robot, s, runs, plant, sensor, actuator, controllers, observers)


def _run(robot: Robot, s: BatchSettings, runs: Runs, plant, sensor, actuator, controllers, observers) -> BatchResult:
    """The batch on the compiled sample period when every part has a compiled form, else on
    the parts' Python batch forms; its result with ``info`` and the per-run ``run_info``."""
    h, n_steps, every = s.grid
    candidates = _thread_candidates(s.num_threads, runs.n)
    report = _progress.resolve(s.progress, f"simulate_batch {robot.name} ({runs.n} runs)")
    plan, why = native.choose(robot, runs.ctrls, runs.obss, plant, sensor, actuator, h, s.substeps, every,
                              s.velocity_bound)  # fmt: skip
    if plan is not None and len(runs.trajs) > 1 and runs.n * (n_steps + 1) * robot.nq * 24 > MAX_COMPILED_REF_BYTES:
        plan, why = None, "the per-run references would not fit in memory whole"
    engine = Lockstep(robot, runs.trajs, runs.states, h, n_steps, every, float(s.velocity_bound))
    if plan is not None:
        reports, forms, thread_info, wall = _run_compiled(engine, plan, robot, runs, controllers, candidates)
    else:
        parts = (runs.ctrls, runs.obss, plant, sensor, actuator)
        reports, forms, thread_info, wall = _run_python(engine, robot, parts, runs.states, s, candidates, report)
    if report:
        report(1.0)
    info = {
        "robot": robot.name,
        "mode": "sampled",
        "t_final": float(s.t_final),
        **runs.ctrls[0].describe(),
        **runs.obss[0].describe(),
        "plant": plant.describe(),
        "rate": float(s.rate),
        "plant_integrator": f"RK4 x{s.substeps} per sample",
        "hold": "zero-order",
        "engine": "simulate_batch (loop core on the parts' batch forms)",
        "sample_period": native.describe(plan, why),
        "batch_forms": forms,
        **thread_info,
        "n_runs": runs.n,
        **reports,
    }
    return _finish_batch(engine, robot, info, controllers, observers, s.discretization, runs, wall)


def _check_recording(robot: Robot, s: BatchSettings, n_runs: int, n_references: int) -> None:
    """Refuse recording buffers above :data:`MAX_RECORD_BYTES`, naming an output_dt and a number
    of runs that fit."""
    h, n_steps, every = s.grid
    n_rec = n_steps // every + 1
    need = n_runs * n_rec * robot.nv * 8 * (5 + (3 if n_references > 1 else 0))
    if need > MAX_RECORD_BYTES:
        raise ConfigError(
            f"recording {n_runs} runs × {n_rec} samples × {robot.nv} joints needs {need / 2**30:.1f} GiB "
            f"(limit {MAX_RECORD_BYTES / 2**30:.0f} GiB); pass a coarser output_dt (e.g. "
            f"{every * h * max(2, int(np.ceil(need / MAX_RECORD_BYTES))):g} s) or at most "
            f"{max(1, int(MAX_RECORD_BYTES // (need / n_runs)))} runs"
        )


def _thread_candidates(num_threads: int | None, n_runs: int) -> tuple[int, ...]:
    """The thread counts to choose from: the one asked for (at most N), or 1 and one per
    :data:`RUNS_PER_THREAD` runs up to the cores (a thread costs more than it saves on a
    handful of runs)."""
    if num_threads is None:
        most = min(_available_cores(), max(1, n_runs // RUNS_PER_THREAD))
        return tuple(sorted({1, most}))
    return (min(num_threads, n_runs),)


def _run_compiled(engine: Lockstep, plan, robot: Robot, runs: Runs, controllers, candidates):
    """The batch on the compiled sample period: ``(reports, batch_forms, thread info, wall time)``."""
    if controllers is None:  # the default controllers run in the RNEA form, as their batch form does
        check_property3(robot, what="the batch form of BacksteppingController (the RNEA form of eq. 14)")
        plan.use_torque_form("rnea")
    t0 = time.perf_counter()
    reports, used = engine.run_compiled(plan, runs.states, candidates)
    wall = time.perf_counter() - t0
    forms = dict.fromkeys(("controller", "observer", "plant"), "compiled")
    most = max(used, key=used.__getitem__)
    return reports, forms, {"num_threads": most, "thread_runs": {str(k): v for k, v in used.items()}}, wall


def _run_python(engine: Lockstep, robot: Robot, parts: tuple, states, s: BatchSettings, candidates, report):
    """The batch on the parts' Python batch forms (one :class:`~armtrack.simulation.period.Period`
    of them): ``(reports, batch_forms, thread info, wall time)``."""
    ctrls, obss, plant, sensor, actuator = parts
    h, n = s.grid[0], len(states)
    period = Period(
        observer=obss[0].start_batch(obss, robot, [st.q_hat for st in states], h),
        controller=ctrls[0].start_batch(ctrls, robot, h),
        plant=plant.start_batch(n, h, s.substeps),
        sensor=None if sensor is None else sensor.start_batch(robot, n),
        actuator=None if actuator is None or actuator.is_identity else actuator.start_batch(robot, n, h),
    )
    t0 = time.perf_counter()
    threads = ThreadChooser(candidates)
    engine.run(period, threads, report)
    wall = time.perf_counter() - t0
    forms = {
        "controller": type(period.controller).__name__,
        "observer": type(period.observer).__name__,
        "plant": type(period.plant).__name__,
    }
    thread_info = {"num_threads": threads.most_used(), "thread_steps": {str(k): v for k, v in threads.steps.items()}}
    return period.reports(), forms, thread_info, wall


def _finish_batch(engine, robot, info, controllers, observers, discretization, runs: Runs, wall) -> BatchResult:
    if controllers is None:
        info.update(controller="BacksteppingController", form="rnea")
    if observers is None:
        info.update(observer="LinearVelocityObserver", discretization=discretization)
    run_info = tuple(
        {
            "batch_index": i,
            **({} if controllers is not None else {"Lambda1": g[0].to_list(), "K1": g[1].to_list()}),
            **({} if observers is not None else {"L_d": g[2].to_list()}),
            **({} if controllers is None else {"controller": c.describe()}),
            **({} if observers is None else {"observer": o.describe()}),
            "initial_state": {"q0": st.q.tolist(), "v0": st.v.tolist(), "q_hat0": st.q_hat.tolist()},
        }
        for i, (g, st, c, o) in enumerate(zip(runs.gain_sets, runs.states, runs.ctrls, runs.obss, strict=True))
    )
    return engine.result(robot, info, run_info, wall)


def _available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


__all__ = ["MAX_COMPILED_REF_BYTES", "MAX_RECORD_BYTES", "RUNS_PER_THREAD", "GainSet", "GainsArg", "simulate_batch"]
