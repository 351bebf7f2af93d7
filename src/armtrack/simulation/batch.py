"""N sampled closed loops in lockstep: the loop of :mod:`armtrack.simulation.loop` on the parts'
batch forms.

Every run is the loop of :func:`armtrack.simulate` in ``mode="sampled"``: at each sample
tₖ = k h the period of :mod:`armtrack.simulation.loop` (sensor → observer → controller →
actuator → plant, τ held). By default the parts are the paper's pair, per run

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
from collections.abc import Callable, Mapping, Sequence

import numpy as np

import armtrack._validation as _validation
from armtrack.errors import ConfigError, ShapeError
from armtrack.gains import MDIAG, Gain, GainSet
from armtrack.io import progress as _progress
from armtrack.parts.actuators.actuator import Actuator
from armtrack.parts.controllers import BacksteppingController, Controller
from armtrack.parts.controllers.backstepping import check_property3
from armtrack.parts.observers import LinearVelocityObserver, Observer
from armtrack.parts.observers.linear import DISCRETIZATIONS
from armtrack.parts.plants import PinocchioPlant, Plant
from armtrack.parts.sensors.encoder import Encoder
from armtrack.robot import Robot
from armtrack.simulation import loop as core
from armtrack.simulation import native
from armtrack.simulation.batch_result import BatchResult
from armtrack.simulation.integrators import sample_grid
from armtrack.simulation.lockstep import Lockstep, ThreadChooser
from armtrack.simulation.simulate import initial_state
from armtrack.trajectories import Trajectory

#: recording buffers larger than this (bytes) are refused; choose a coarser ``output_dt``
MAX_RECORD_BYTES = 4 * 2**30
#: by default, one thread per this many runs (up to the number of cores)
RUNS_PER_THREAD = 32
#: per-run references larger than this (bytes) keep a batch on the Python path (which
#: evaluates them in chunks); the compiled path needs them whole
MAX_COMPILED_REF_BYTES = 2**29


GainsArg = GainSet | Mapping[str, object] | tuple | Sequence[GainSet | tuple] | np.ndarray | None


def simulate_batch(
    robot: Robot,
    trajectory: Trajectory | None = None,
    *,
    q0s: object = None,
    v0s: object = None,
    q_hat0s: object = None,
    gains: GainsArg = None,
    trajectories: Sequence[Trajectory] | None = None,
    t_final: float = 10.0,
    rate: float = 1000.0,
    output_dt: float | None = None,
    substeps: int = 1,
    discretization: str = "euler",
    velocity_bound: float = 1e3,
    num_threads: int | None = None,
    progress: bool | Callable[[float], None] | None = None,
    controllers: Controller | Sequence[Controller] | None = None,
    observers: Observer | Sequence[Observer] | None = None,
    plant: Plant | None = None,
    sensor: Encoder | None = None,
    actuator: Actuator | None = None,
) -> BatchResult:
    """Simulate N sampled closed loops of ``robot`` in lockstep.

    The number of runs N is the common length of whichever per-run argument is given
    (``q0s``, ``v0s``, ``q_hat0s``, a per-run ``gains``, ``trajectories``); N = 1 if none is.
    Run i equals ``simulate(robot, trajectory_i, BacksteppingController(robot, Λ1_i, K1_i),
    LinearVelocityObserver(robot, L_d_i, discretization=...), mode="sampled", ...)`` to
    round-off (1e-10 over 10 s).

    Args:
        robot: plant and controller model.
        trajectory: reference shared by all runs (joint coordinates, ``robot.nv`` of them).
        q0s, v0s, q_hat0s: per-run initial state, ``(N, nv)`` joint coordinates (or ``(N, nq)``
            configurations for q0s/q_hat0s); defaults as :func:`armtrack.simulation.initial_state`
            (q0 = 0, q̇0 = 0, q̂0 = q0).
        gains: for every run: ``None`` (the paper's gains), one :class:`GainSet`, a mapping
            ``{"Lambda1": …, "K1": …, "L_d": …}`` (missing ones the paper's) or a tuple
            ``(Lambda1, K1, L_d)``; per run: a list of N :class:`GainSet` or triples, or an array of
            shape ``(N, 3, nv)`` (diagonal gains) or ``(N, 3, nv, nv)``. Each gain is a number,
            a per-joint vector or a matrix; K1 may also be ``"mdiag:s"``, K1 = s·diag(M(q0)) with
            each run's own q0 (as in ``armtrack track --gains K1=mdiag:30``).
        trajectories: one reference per run (instead of ``trajectory``), e.g. a parameter sweep.
        t_final: duration (s), a whole number of sample periods.
        rate: controller/observer sampling rate (Hz).
        output_dt: spacing of the recorded samples (s), a multiple of 1/rate; default every
            sample. Recording costs N × T × nv × 40 bytes: use a coarser spacing for big batches.
        substeps: RK4 steps of the plant per sample.
        discretization: the observer's rule, ``"euler"`` or ``"exact"``.
        velocity_bound: a joint speed above this (rad/s) counts as divergence of that run.
        num_threads: threads of the parallel RNEA/ABA (at most N). Default: chosen while the
            batch runs between 1 and one per :data:`RUNS_PER_THREAD` runs up to all the cores
            this process may use, whichever is faster (see :class:`ThreadChooser`); the
            results do not depend on it.
        progress: ``True`` for a progress line on stderr, or a callable taking the fraction done.
        controllers, observers: instead of ``gains``: one controller (observer) for all runs or
            one per run, of any kind; built for ``robot``'s joints (their own model may differ).
            Those with a batch form run vectorised, the others one run at a time.
        plant: the arm driven (default ``PinocchioPlant.ideal(robot)``).
        sensor, actuator: stages as in :func:`armtrack.simulate` (the same for every run;
            each run's encoder noise comes from its own generator seeded with ``sensor.seed``).

    Returns:
        The :class:`BatchResult`; ``result.run(i)`` is run i as a ``SimulationResult``.

    Raises:
        ConditionError: the robot's Coriolis matrix is not in Christoffel form (Property 3),
            which the RNEA form of eq. (14) needs; use :func:`armtrack.simulate` with
            ``form="matrix"`` then.
        ConfigError, ShapeError, GainError: bad settings, gains or initial states (the message
            names the run).
    """
    _validation.real(t_final, "t_final", "a positive number of seconds", minimum=0.0)
    _validation.real(rate, "rate", "a positive frequency in Hz", minimum=0.0)
    if discretization not in DISCRETIZATIONS:
        raise ConfigError(f"discretization must be one of {DISCRETIZATIONS}, got {discretization!r}")
    _validation.integer(substeps, "substeps", minimum=1, expected="an integer ≥ 1")
    _validation.real(velocity_bound, "velocity_bound", "a positive speed in rad/s", minimum=0.0, allow_inf=True)
    h, n_steps, every = sample_grid(t_final, rate, output_dt)

    trajs = _trajectories(robot, trajectory, trajectories)
    if gains is not None and (controllers is not None or observers is not None):
        raise ConfigError("simulate_batch: give gains= or controllers=/observers=, not both")
    n_runs = _batch_size(
        robot, q0s=q0s, v0s=v0s, q_hat0s=q_hat0s, gains=gains, trajectories=trajectories,
        controllers=_per_run(controllers), observers=_per_run(observers),
    )  # fmt: skip
    states = _initial_states(robot, n_runs, q0s, v0s, q_hat0s)
    gain_sets = _gain_sets(robot, gains, n_runs, [s.q for s in states])
    ctrls = _members(controllers, n_runs, "controllers") or _controllers(robot, gain_sets, n_runs)
    obss = _members(observers, n_runs, "observers") or _observers(robot, gain_sets, n_runs, discretization)
    plant = PinocchioPlant.ideal(robot) if plant is None else plant
    plant.check_step(h, int(substeps), states[0].q)
    n_rec = n_steps // every + 1
    need = n_runs * n_rec * robot.nv * 8 * (5 + (3 if len(trajs) > 1 else 0))
    if need > MAX_RECORD_BYTES:
        raise ConfigError(
            f"recording {n_runs} runs × {n_rec} samples × {robot.nv} joints needs {need / 2**30:.1f} GiB "
            f"(limit {MAX_RECORD_BYTES / 2**30:.0f} GiB); pass a coarser output_dt (e.g. "
            f"{every * h * max(2, int(np.ceil(need / MAX_RECORD_BYTES))):g} s)"
        )
    if num_threads is None:  # a thread costs more than it saves on a handful of runs
        most = min(_available_cores(), max(1, n_runs // RUNS_PER_THREAD))
        candidates = tuple(sorted({1, most}))
    elif int(num_threads) != num_threads or num_threads < 1:
        raise ConfigError(f"num_threads must be a positive integer, got {num_threads!r}")
    else:
        candidates = (min(int(num_threads), n_runs),)
    report = _progress.resolve(progress, f"simulate_batch {robot.name} ({n_runs} runs)")

    plan, why = native.choose(robot, ctrls, obss, plant, sensor, actuator, h, substeps, every, velocity_bound)
    if plan is not None and len(trajs) > 1 and n_runs * (n_steps + 1) * robot.nq * 24 > MAX_COMPILED_REF_BYTES:
        plan, why = None, "the per-run references would not fit in memory whole"
    engine = Lockstep(robot, trajs, states, h, n_steps, every, float(velocity_bound))
    if plan is not None:
        if controllers is None:  # the default controllers run in the RNEA form, as their batch form does
            check_property3(robot, what="the batch form of BacksteppingController (the RNEA form of eq. 14)")
            plan.use_torque_form("rnea")
        t0 = time.perf_counter()
        reports, used = engine.run_compiled(plan, states, candidates)
        wall = time.perf_counter() - t0
        forms = dict.fromkeys(("controller", "observer", "plant"), "compiled")
        most = max(used, key=used.__getitem__)
        thread_info = {"num_threads": most, "thread_runs": {str(k): v for k, v in used.items()}}
    else:
        reports, forms, thread_info, wall = _run_python(
            engine, robot, ctrls, obss, plant, sensor, actuator, states, h, substeps, n_runs, candidates, report
        )
    if report:
        report(1.0)

    info = {
        "robot": robot.name,
        "mode": "sampled",
        "t_final": float(t_final),
        **ctrls[0].describe(),
        **obss[0].describe(),
        "plant": plant.describe(),
        "rate": float(rate),
        "plant_integrator": f"RK4 x{int(substeps)} per sample",
        "hold": "zero-order",
        "engine": "simulate_batch (loop core on the parts' batch forms)",
        "sample_period": native.describe(plan, why),
        "batch_forms": forms,
        **thread_info,
        "n_runs": n_runs,
        **reports,
    }
    return _finish_batch(
        engine, robot, info, controllers, observers, discretization, gain_sets, states, ctrls, obss, wall
    )


def _run_python(engine, robot, ctrls, obss, plant, sensor, actuator, states, h, substeps, n_runs, candidates, report):
    """The batch on the parts' Python batch forms: ``(reports, batch_forms, thread info, wall time)``."""
    parts = core.Parts(
        observer=obss[0].start_batch(obss, robot, [s.q_hat for s in states], h),
        controller=ctrls[0].start_batch(ctrls, robot, h),
        plant=plant.start_batch(n_runs, h, int(substeps)),
        sensor=None if sensor is None else sensor.start_batch(robot, n_runs),
        actuator=None if actuator is None or actuator.is_identity else actuator.start_batch(robot, n_runs, h),
    )
    t0 = time.perf_counter()
    threads = ThreadChooser(candidates)
    engine.run(parts, threads, report)
    wall = time.perf_counter() - t0
    forms = {
        "controller": type(parts.controller).__name__,
        "observer": type(parts.observer).__name__,
        "plant": type(parts.plant).__name__,
    }
    thread_info = {"num_threads": threads.most_used(), "thread_steps": {str(k): v for k, v in threads.steps.items()}}
    return parts.reports(), forms, thread_info, wall


def _finish_batch(engine, robot, info, controllers, observers, discretization, gain_sets, states, ctrls, obss, wall):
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
            "initial_state": {"q0": s.q.tolist(), "v0": s.v.tolist(), "q_hat0": s.q_hat.tolist()},
        }
        for i, (g, s, c, o) in enumerate(zip(gain_sets, states, ctrls, obss, strict=True))
    )
    return engine.result(robot, info, run_info, wall)


def _per_run(x: object) -> object:
    """A sequence of components counts as per-run (its length is N); one component does not."""
    return x if isinstance(x, (list, tuple)) else None


def _members(x: object, n: int, name: str) -> list | None:
    if x is None:
        return None
    members = list(x) if isinstance(x, (list, tuple)) else [x] * n
    for i, m in enumerate(members):
        want = Controller if name == "controllers" else Observer
        if not isinstance(m, want):
            raise ConfigError(f"simulate_batch: {name}[{i}] is a {type(m).__name__}, not an armtrack {want.__name__}")
    return members


def _controllers(robot: Robot, gain_sets, n: int) -> list[Controller]:
    """One BacksteppingController per distinct (Λ1, K1); runs with the same gains share it."""
    made: dict[tuple[int, int], Controller] = {}
    return [made.setdefault((id(g[0]), id(g[1])), BacksteppingController(robot, g[0], g[1])) for g in gain_sets]


def _observers(robot: Robot, gain_sets, n: int, discretization: str) -> list[Observer]:
    made: dict[int, Observer] = {}
    return [
        made.setdefault(id(g[2]), LinearVelocityObserver(robot, g[2], discretization=discretization)) for g in gain_sets
    ]


# ---------------------------------------------------------------------- argument resolution
def _available_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def _trajectories(robot: Robot, trajectory, trajectories) -> list[Trajectory]:
    if (trajectory is None) == (trajectories is None):
        raise ConfigError(
            "simulate_batch needs exactly one of trajectory (shared by all runs) and trajectories "
            "(one per run); got " + ("neither" if trajectory is None else "both")
        )
    trajs = [trajectory] if trajectories is None else list(trajectories)
    if not trajs:
        raise ConfigError("simulate_batch: trajectories is empty; give one trajectory per run")
    for i, tr in enumerate(trajs):
        if not isinstance(tr, Trajectory):
            raise ConfigError(f"simulate_batch: trajectory {i} is a {type(tr).__name__}, not an armtrack Trajectory")
        tr.check_size(robot.nv, f"robot '{robot.name}'")
    return trajs


def _length(x: object, name: str) -> int | None:
    if x is None or isinstance(x, (GainSet, Mapping)) or (name == "gains" and _one_triple(x)):
        return None
    try:
        return len(x)  # type: ignore[arg-type]
    except TypeError:
        hint = (
            "one GainSet for all runs, or one GainSet / (Lambda1, K1, L_d) per run"
            if name == "gains"
            else "an (N, n) array, one row per run"
        )
        raise ShapeError(f"simulate_batch: {name} must be {hint}; got {x!r}") from None


def _batch_size(robot: Robot, **per_run: object) -> int:
    sizes = {name: _length(value, name) for name, value in per_run.items()}
    sizes = {k: n for k, n in sizes.items() if n is not None}
    if not sizes:
        return 1
    if len(set(sizes.values())) > 1:
        raise ShapeError(
            "simulate_batch: the per-run arguments disagree on the number of runs: "
            + ", ".join(f"{k} has {n}" for k, n in sizes.items())
            + "; give each one entry per run"
        )
    n = next(iter(sizes.values()))
    if n < 1:
        raise ShapeError(f"simulate_batch: {next(iter(sizes))} is empty; give at least one run")
    return n


def _one_triple(x: object) -> bool:
    """A tuple ``(Lambda1, K1, L_d)`` of gains (not a sequence of per-run entries)."""
    return isinstance(x, tuple) and len(x) == 3 and not any(isinstance(g, (GainSet, tuple, Mapping)) for g in x)


def _gain_sets(robot: Robot, gains: GainsArg, n: int, q0s: Sequence[np.ndarray]) -> list[tuple[Gain, Gain, Gain]]:
    nv = robot.nv

    def gain(value: object, name: str, i: int | None) -> Gain:
        tag = "" if i is None else f"[{i}]"
        if isinstance(value, str) and value.strip().startswith(MDIAG):
            if name != "K1":
                raise ConfigError(f"simulate_batch: {name}{tag} = {value!r}: '{MDIAG}' applies to K1 only")
            try:
                scale = float(value.strip()[len(MDIAG) :])
            except ValueError:
                raise ConfigError(f"simulate_batch: K1{tag} = {value!r}: write 'mdiag:S' with S a number") from None
            q0 = q0s[0 if i is None else i]
            return Gain.of(np.diag(scale * np.diag(robot.mass_matrix(q0))), nv, f"K1{tag}")
        return Gain.of(value, nv, f"{name}{tag}")

    def build(L1, K1, Ld, i: int | None) -> tuple[Gain, Gain, Gain]:
        return gain(L1, "Lambda1", i), gain(K1, "K1", i), gain(Ld, "L_d", i)

    if gains is None:
        gains = GainSet()
    if isinstance(gains, Mapping):
        unknown = sorted(set(gains) - {"Lambda1", "K1", "L_d"})
        if unknown:
            raise ConfigError(f"simulate_batch: unknown gains {unknown}; the gains are Lambda1, K1, L_d")
        gains = GainSet(**gains)
    if _one_triple(gains):
        gains = GainSet(*gains)
    if isinstance(gains, GainSet):
        mdiag = isinstance(gains.K1, str)
        if mdiag:  # K1 scaled by each run's own M(q0)
            return [build(gains.Lambda1, gains.K1, gains.L_d, i) for i in range(n)]
        one = build(gains.Lambda1, gains.K1, gains.L_d, None)
        return [one] * n
    if isinstance(gains, np.ndarray):
        if gains.ndim not in (3, 4) or gains.shape[1] != 3 or gains.shape[2:] not in ((nv,), (nv, nv)):
            raise ShapeError(
                f"simulate_batch: a gains array must have shape (N, 3, {nv}) (diagonals of Λ1, K1, L_d) "
                f"or (N, 3, {nv}, {nv}); got {gains.shape}"
            )
        return [build(*g, i) for i, g in enumerate(gains)]
    out = []
    for i, g in enumerate(gains):
        if isinstance(g, GainSet):
            out.append(build(g.Lambda1, g.K1, g.L_d, i))
        elif isinstance(g, (tuple, list)) and len(g) == 3:
            out.append(build(*g, i))
        else:
            raise ConfigError(
                f"simulate_batch: gains[{i}] must be a GainSet or a (Lambda1, K1, L_d) triple, got {g!r}; for "
                "the same gains in every run pass one tuple (Lambda1, K1, L_d), a GainSet or a mapping"
            )
    return out


def _rows(x: object, n: int, name: str) -> list[object]:
    if x is None:
        return [None] * n
    arr = np.asarray(x, dtype=float)
    if arr.ndim != 2:
        raise ShapeError(f"simulate_batch: {name} must be an (N, n) array, one row per run; got shape {arr.shape}")
    return list(arr)


def _initial_states(robot: Robot, n: int, q0s, v0s, q_hat0s):
    rows = zip(_rows(q0s, n, "q0s"), _rows(v0s, n, "v0s"), _rows(q_hat0s, n, "q_hat0s"), strict=True)
    return [initial_state(robot, q0, v0, qh0, tag=f"s[{i}]") for i, (q0, v0, qh0) in enumerate(rows)]
