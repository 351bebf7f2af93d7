"""One closed-loop run of a comparison (robot × scheme × scenario × ω × reference), its figures of
merit, and many of them on every core.

Figures of merit, over the scored window t ≥ settle_time unless stated:

* ``rms_error``, ``max_error``: RMS and max of ‖q − q_d‖₂ (rad);
* ``rms_torque`` (whole run, RMS of ‖τ‖₂) and ``peak_torque`` (whole run, max |τ_j|) (N·m);
* ``torque_tv``: total variation of τ per second, Σₖ ‖τₖ₊₁ − τₖ‖₁ / duration (N·m/s), chatter;
* ``saturated``: fraction of samples with at least one joint at its torque limit;
* ``rms_velocity_error``: RMS of ‖q̇ − q̂̇‖₂ (rad/s);
* ``diverged`` and ``diverged_at`` (s): the run left its bounds (``DivergenceError``).
"""

from __future__ import annotations

import os
import time
import warnings
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import asdict, dataclass

import numpy as np

from armtrack.compare.robots import RobotCase, robot_case
from armtrack.compare.scenarios import Scenario
from armtrack.compare.schemes import SCHEMES
from armtrack.errors import ConfigError, DivergenceError
from armtrack.parts.actuators.actuator import Actuator
from armtrack.parts.plants import PinocchioPlant
from armtrack.parts.sensors.encoder import Encoder
from armtrack.simulation import simulate

#: spacing (s) of the ‖q − q_d‖ trace kept for the figures
TRACE_DT = 0.01
#: continuous-mode tolerances (rtol = atol); the ideal loop's scored errors are ≥ 1e-6 rad
CONTINUOUS_TOL = 1e-7


@dataclass(frozen=True)
class Task:
    """One run: ``role`` is ``"evaluation"`` or ``"tuning"``; ``bandwidth`` ω (rad/s)."""

    robot: str
    scheme: str
    scenario: Scenario
    bandwidth: float
    role: str = "evaluation"


def controller_model(case: RobotCase, scenario: Scenario):
    """The controllers' and observers' model: the plant's robot, or its mass-scaled copy."""
    if scenario.mass_scale == (1.0,):
        return case.robot
    factors = [scenario.mass_scale[i % len(scenario.mass_scale)] for i in range(case.robot.model.njoints - 1)]
    return case.robot.with_scaled_inertia(factors)


def loop_parts(case: RobotCase, scenario: Scenario, q0: np.ndarray) -> dict:
    """The ``simulate`` keywords of the scenario's plant, sensor and actuator stages (a plant
    with friction gets the fewest RK4 substeps its stiffness check accepts from q0)."""
    kw: dict = {}
    if scenario.encoder_bits or scenario.noise_std or scenario.sensor_delay:
        step = 2 * np.pi / 2**scenario.encoder_bits if scenario.encoder_bits else 0.0
        kw["sensor"] = Encoder(step, scenario.noise_std, scenario.seed, delay=scenario.sensor_delay)
    if scenario.torque_limits or scenario.actuator_delay:
        limits = case.effort_limits if scenario.torque_limits else None
        kw["actuator"] = Actuator(limits=limits, delay=scenario.actuator_delay)
    if scenario.needs_plant_effects:
        lim = case.effort_limits
        plant = PinocchioPlant(
            case.robot,
            damping=scenario.damping * lim,
            friction=scenario.friction * lim,
            friction_velocity=scenario.friction_velocity,
        )
        kw["plant"] = plant
        if scenario.sampled:
            kw["substeps"] = fewest_substeps(plant, 1.0 / scenario.rate, q0)
    return kw


def fewest_substeps(plant: PinocchioPlant, h: float, q0: np.ndarray, most: int = 16) -> int:
    """The fewest RK4 substeps per period h that the plant's stiffness check accepts at q0."""
    q = plant.robot.to_configuration(q0)
    for n in range(1, most + 1):
        try:
            plant.check_step(h, n, q)
        except ConfigError:
            continue
        return n
    return most


def run_task(task: Task) -> dict:
    """Run one task; return its row (figures of merit) with the ‖q − q_d‖ trace under ``"trace"``
    and the run's wall time under ``"seconds"``."""
    t0 = time.perf_counter()
    row = _run_task(task)
    return {**row, "seconds": round(time.perf_counter() - t0, 3)}


def _run_task(task: Task) -> dict:
    case = robot_case(task.robot)
    scheme, scenario = SCHEMES[task.scheme], task.scenario
    row = {
        "robot": task.robot,
        "scheme": task.scheme,
        "scenario": scenario.name,
        "bandwidth": task.bandwidth if scheme.tunable else None,
        "role": task.role,
        "status": "ok",
        "diverged": False,
        "diverged_at": None,
    }
    if scheme.sampled_only and not scenario.sampled:
        return {**row, "status": "n/a", "note": "a sampled-data filter: no continuous-time form"}
    traj, q0, t_final, settle = case.reference(task.role)
    model = controller_model(case, scenario)
    controller, observer = scheme.build(case, model, scenario, task.bandwidth)
    kw = loop_parts(case, scenario, q0)
    if scenario.sampled:
        kw.update(mode="sampled", rate=scenario.rate, check_stability=False)
    else:
        kw.update(mode="continuous", rtol=CONTINUOUS_TOL, atol=CONTINUOUS_TOL, output_dt=1e-3)
    limits = case.effort_limits if (scenario.torque_limits or task.scheme == "high_gain") else None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = simulate(case.robot, traj, controller, observer, t_final=t_final, q0=q0, **kw)
    except DivergenceError as exc:
        partial = exc.partial
        out = {**row, "diverged": True, "diverged_at": float(exc.time), "status": "diverged"}
        return {**out, **_merit(partial, settle, limits, scored=False), "trace": _trace(partial)}
    except ConfigError as exc:
        return {**row, "status": "refused", "note": str(exc)}
    return {**row, **_merit(result, settle, limits), "trace": _trace(result)}


def _merit(res, settle: float, limits: np.ndarray | None, *, scored: bool = True) -> dict:
    """The figures of merit of the module docstring (NaN-free: a diverged run scores inf)."""
    t = res.t
    if len(t) < 2:
        return {k: float("inf") for k in ("rms_error", "max_error", "rms_velocity_error")}
    z = np.linalg.norm(res.tracking_error, axis=1)
    win = t >= settle if scored and t[-1] >= settle else np.ones_like(t, dtype=bool)
    tau = res.tau
    dtau = np.abs(np.diff(tau[win], axis=0)).sum()
    duration = max(t[win][-1] - t[win][0], 1e-12)
    vel = np.linalg.norm(res.v - res.v_hat, axis=1)
    sat = info_saturation(res.info)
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


def _trace(res) -> dict:
    if len(res.t) == 0:
        return {"t": [], "error": []}
    every = max(1, round(TRACE_DT / max(res.t[1] - res.t[0], 1e-12))) if len(res.t) > 1 else 1
    z = np.linalg.norm(res.tracking_error, axis=1)
    return {"t": res.t[::every].tolist(), "error": z[::every].tolist()}


def run_all(
    tasks: Iterable[Task], *, workers: int | None = None, progress: Callable[[float], None] | None = None
) -> list[dict]:
    """Every task, on ``workers`` processes (default: all cores; 1 runs in this process)."""
    tasks = list(tasks)
    workers = workers or os.cpu_count() or 1
    rows: list[dict] = []
    if workers == 1 or len(tasks) <= 1:
        for i, task in enumerate(tasks):
            rows.append(run_task(task))
            if progress:
                progress((i + 1) / len(tasks))
        return rows
    # costliest first so that the pool does not end on one long run
    order = sorted(range(len(tasks)), key=lambda i: -_cost(tasks[i]))
    out: list[dict | None] = [None] * len(tasks)
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(run_task, tasks[i]): i for i in order}
        for done, future in enumerate(as_completed(futures)):
            out[futures[future]] = future.result()
            if progress:
                progress((done + 1) / len(tasks))
    return [r for r in out if r is not None]


def _cost(task: Task) -> float:
    """A rough relative cost, for scheduling only."""
    nv = 7 if task.robot == "panda" else 2
    cont = 3.0 if not task.scenario.sampled else 1.0
    return nv * cont * (0.5 if task.role == "tuning" else 1.0)


def task_key(task: Task) -> tuple:
    return (task.robot, task.scheme, task.scenario.name, task.bandwidth, task.role)


__all__ = ["Task", "asdict", "run_all", "run_task"]
