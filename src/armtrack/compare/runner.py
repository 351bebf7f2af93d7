"""The runs of a comparison (robot × scheme × scenario × ω × reference), their figures of merit,
and the task the study executors ship to their workers (:func:`run_chunk`).

Figures of merit, over the scored window t ≥ settle_time unless stated:

* ``rms_error``, ``max_error``: RMS and max of ‖q − q_d‖₂ (rad);
* ``rms_torque`` (whole run, RMS of ‖τ‖₂) and ``peak_torque`` (whole run, max |τ_j|) (N·m);
* ``torque_tv``: total variation of τ per second, Σₖ ‖τₖ₊₁ − τₖ‖₁ / duration (N·m/s), chatter;
* ``saturated``: fraction of samples with at least one joint at its torque limit;
* ``rms_velocity_error``: RMS of ‖q̇ − q̂̇‖₂ (rad/s);
* ``diverged`` and ``diverged_at`` (s): the run left its bounds (``DivergenceError``).

A chunk is a tuple of tasks. Tasks that differ only in ω, on the same robot, scenario, scheme
and reference in a sampled loop (the tuned column's grid), run as one lockstep batch
(:func:`~armtrack.simulation.simulate_batch`, one thread: the workers are the parallelism;
its rows say ``lockstep``: the batch's size) when the compiled sample period runs their parts;
any other task runs on its own (:func:`~armtrack.simulation.simulate`): a batch of parts that
only have Python forms steps its runs one after the other and costs more than single runs.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from armtrack.compare import parts
from armtrack.compare.robots import robot_case
from armtrack.compare.scenarios import Scenario
from armtrack.compare.schemes import SCHEMES, Scheme
from armtrack.errors import ArmtrackError, ConfigError, DivergenceError
from armtrack.simulation import simulate, simulate_batch

#: spacing (s) of the ‖q − q_d‖ trace kept for the figures
TRACE_DT = 0.01
#: continuous-mode tolerances (rtol = atol); the ideal loop's scored errors are ≥ 1e-6 rad
CONTINUOUS_TOL = 1e-7
ROLES = ("evaluation", "tuning")


@dataclass(frozen=True)
class Task:
    """One run: ``role`` is ``"evaluation"`` or ``"tuning"``; ``bandwidth`` ω (rad/s).

    ``scheme`` is a :class:`Scheme` or the name of one of :data:`SCHEMES`; ``plant`` a plant
    table over the scenario's own (``armtrack compare --plant``); ``base_dir`` the folder a
    ``[model]`` table's files are relative to."""

    robot: str
    scheme: Scheme | str
    scenario: Scenario
    bandwidth: float
    role: str = "evaluation"
    plant: Mapping[str, Any] = field(default_factory=dict)
    base_dir: str = "."

    def __post_init__(self) -> None:
        if isinstance(self.scheme, str):
            if self.scheme not in SCHEMES:
                from armtrack.compare.schemes import resolve_schemes

                resolve_schemes([self.scheme])  # the error with the closest name
            object.__setattr__(self, "scheme", SCHEMES[self.scheme])
        if self.role not in ROLES:
            raise ConfigError(f"Task: role must be one of {ROLES}, got {self.role!r}")

    @property
    def key(self) -> tuple:
        """What identifies the run in a comparison: (robot, scheme, scenario, ω, role)."""
        return (self.robot, self.scheme.name, self.scenario.name, self.bandwidth, self.role)  # type: ignore[union-attr]

    @property
    def group(self) -> tuple:
        """Runs with equal groups differ only in ω and may share a lockstep batch."""
        return (self.robot, self.scheme.name, self.scenario.name, self.role)  # type: ignore[union-attr]


def run_task(task: Task) -> dict:
    """Run one task on its own; its row (figures of merit) with the ‖q − q_d‖ trace under
    ``"trace"`` and the run's wall time under ``"seconds"``."""
    t0 = time.perf_counter()
    row = _single(task)
    return {**row, "seconds": round(time.perf_counter() - t0, 3)}


def run_chunk(chunk: tuple[Task, ...]) -> list[tuple[tuple, dict]]:
    """``(task.key, row)`` of a chunk's tasks, in order: one lockstep batch when they can share
    one (:func:`batchable`), else each on its own. What the executors ship to their workers."""
    rows = _batch(chunk) if len(chunk) > 1 and batchable(chunk) else [run_task(t) for t in chunk]
    return [(t.key, r) for t, r in zip(chunk, rows, strict=True)]


def batchable(tasks: tuple[Task, ...]) -> bool:
    """Whether the tasks differ only in ω in a sampled loop (one robot, scheme, scenario, role)."""
    first = tasks[0]
    return first.scenario.sampled and all(t.group == first.group and t.plant == first.plant for t in tasks)


def _row(task: Task) -> dict:
    scheme = task.scheme
    return {
        "robot": task.robot,
        "scheme": scheme.name,  # type: ignore[union-attr]
        "scenario": task.scenario.name,
        "bandwidth": task.bandwidth if scheme.tunable else None,  # type: ignore[union-attr]
        "role": task.role,
        "status": "ok",
        "diverged": False,
        "diverged_at": None,
    }


def _not_applicable(task: Task) -> dict | None:
    if task.scheme.sampled_only and not task.scenario.sampled:  # type: ignore[union-attr]
        return {**_row(task), "status": "n/a", "note": "a sampled-data filter: no continuous-time form"}
    return None


def _parts(task: Task, model: Any = None) -> tuple[Any, Any, float, float, parts.RunParts]:
    case = robot_case(task.robot)
    traj, q0, t_final, settle = case.reference(task.role)
    built = parts.build(case, task.scheme, task.scenario, task.bandwidth, q0, plant=task.plant,  # type: ignore[arg-type]
                        base_dir=task.base_dir, model=model)  # fmt: skip
    return traj, q0, t_final, settle, built


def _single(task: Task) -> dict:
    row = _row(task)
    skipped = _not_applicable(task)
    if skipped is not None:
        return skipped
    scenario = task.scenario
    try:
        traj, q0, t_final, settle, built = _parts(task)
    except ArmtrackError as exc:
        return {**row, "status": "refused", "note": str(exc)}
    kw = built.stages()
    if scenario.sampled:
        kw.update(mode="sampled", rate=scenario.rate, check_stability=False)
    else:
        kw.update(mode="continuous", rtol=CONTINUOUS_TOL, atol=CONTINUOUS_TOL, output_dt=1e-3)
    robot = robot_case(task.robot).robot
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = simulate(robot, traj, built.controller, built.observer, t_final=t_final, q0=q0, **kw)
    except DivergenceError as exc:
        partial = exc.partial
        out = {**row, "diverged": True, "diverged_at": float(exc.time), "status": "diverged"}
        return {**out, **merit(partial, settle, built.limits, scored=False), "trace": trace(partial)}
    except ConfigError as exc:
        return {**row, "status": "refused", "note": str(exc)}
    return {**row, **merit(result, settle, built.limits), "trace": trace(result)}


def _batch(tasks: tuple[Task, ...]) -> list[dict]:
    """The tasks as one lockstep batch when the compiled sample period can run them all, each on
    its own otherwise (a Python batch of parts without batch forms loops over its runs, at a
    higher cost than single runs). Each run's parts are built on their own (a refusal is that
    run's); they share the controller's model, the plant, sensor and actuator of the first."""
    t0 = time.perf_counter()
    rows: list[dict | None] = [_not_applicable(t) for t in tasks]
    robot = robot_case(tasks[0].robot).robot
    built: dict[int, parts.RunParts] = {}
    for i, task in enumerate(tasks):
        if rows[i] is not None:
            continue
        try:
            traj, q0, t_final, settle, built[i] = _parts(task, next(iter(built.values())).model if built else None)
        except ArmtrackError as exc:
            rows[i] = {**_row(task), "status": "refused", "note": str(exc)}
            continue
        if len(built) == 1 and not _compiled(robot, built[i], tasks[0].scenario.rate):
            return [run_task(t) for t in tasks]
    if not built:
        return [{**r, "seconds": 0.0} for r in rows if r is not None]
    first, members = built[min(built)], sorted(built)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = simulate_batch(
                robot, traj, q0s=np.tile(q0, (len(members), 1)), controllers=[built[i].controller for i in members],
                observers=[built[i].observer for i in members], **first.stages(), t_final=t_final,
                rate=tasks[0].scenario.rate, num_threads=1,
            )  # fmt: skip
    except ConfigError as exc:
        for i in members:
            rows[i] = {**_row(tasks[i]), "status": "refused", "note": str(exc)}
    else:
        for j, i in enumerate(members):
            rows[i] = _batch_row(tasks[i], res, j, settle, first.limits)
    seconds = round((time.perf_counter() - t0) / len(tasks), 3)
    return [{**r, "seconds": seconds} for r in rows if r is not None]


def _compiled(robot: Any, run: parts.RunParts, rate: float) -> bool:
    """Whether the compiled sample period can run these parts: the module is built and every
    part answers its public ``native_form`` (the default plant, the ideal rigid body, always
    does). A batch of them can then run compiled too: its runs differ only in ω and share the
    controller's model."""
    from armtrack.simulation import native

    if native.module() is None:
        return False
    h = 1.0 / rate
    forms = [run.controller.native_form(), run.observer.native_form(h)]
    if run.plant is not None:
        forms.append(run.plant.native_form())
    for stage in (run.sensor, run.actuator):
        if stage is not None:
            form = getattr(stage, "native_form", None)  # a newly registered stage may have none
            forms.append(None if form is None else form(robot))
    return all(f is not None for f in forms)


def _batch_row(task: Task, res: Any, j: int, settle: float, limits: np.ndarray | None) -> dict:
    run = res.run(j)
    row = _row(task)
    # the batch's actuator counters are over all its runs: this run's saturation from its own τ
    if res.diverged[j]:
        out = {**row, "diverged": True, "diverged_at": float(res.diverged_at[j]), "status": "diverged"}
        return {**out, **merit(run, settle, limits, scored=False, counted=False), "trace": trace(run)}
    return {**row, **merit(run, settle, limits, counted=False), "trace": trace(run), "lockstep": res.n_runs}


def merit(res: Any, settle: float, limits: np.ndarray | None, *, scored: bool = True, counted: bool = True) -> dict:
    """The figures of merit of the module docstring (NaN-free: a diverged run scores inf).
    ``counted``: take the saturated fraction from the actuator's own count when the run has one
    (else from τ against ``limits``)."""
    t = res.t
    if len(t) < 2:
        return {k: float("inf") for k in ("rms_error", "max_error", "rms_velocity_error")}
    z = np.linalg.norm(res.tracking_error, axis=1)
    win = t >= settle if scored and t[-1] >= settle else np.ones_like(t, dtype=bool)
    tau = res.tau
    dtau = np.abs(np.diff(tau[win], axis=0)).sum()
    duration = max(t[win][-1] - t[win][0], 1e-12)
    vel = np.linalg.norm(res.v - res.v_hat, axis=1)
    sat = info_saturation(res.info) if counted else None
    if sat is None:
        sat = 0.0 if limits is None else float(np.mean(np.any(np.abs(tau) >= limits * (1 - 1e-12), axis=1)))
    inf = float("inf")
    return {
        "rms_error": float(np.sqrt(np.mean(z[win] ** 2))) if scored else inf,
        "max_error": float(z[win].max()) if scored else inf,
        "rms_torque": float(np.sqrt(np.mean(np.sum(tau**2, axis=1)))),
        "peak_torque": float(np.abs(tau).max()),
        "torque_tv": float(dtau / duration),
        "saturated": sat,
        "rms_velocity_error": float(np.sqrt(np.mean(vel[win] ** 2))) if scored else inf,
    }


def info_saturation(info: dict) -> float | None:
    """The actuator stage's own count of saturated samples, when the loop recorded one."""
    act = info.get("actuator")
    if isinstance(act, dict) and "saturated_fraction" in act:
        return float(act["saturated_fraction"])
    return None


def trace(res: Any) -> dict:
    """‖q − q_d‖ every :data:`TRACE_DT` (the figures' lines)."""
    if len(res.t) == 0:
        return {"t": [], "error": []}
    every = max(1, round(TRACE_DT / max(res.t[1] - res.t[0], 1e-12))) if len(res.t) > 1 else 1
    z = np.linalg.norm(res.tracking_error, axis=1)
    return {"t": res.t[::every].tolist(), "error": z[::every].tolist()}


__all__ = ["Task", "batchable", "merit", "run_chunk", "run_task"]
