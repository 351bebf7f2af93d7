"""One task of a study: simulate a chunk of runs and return one table row per run.

This is the function every executor ships to its workers (:func:`run_chunk`); it imports
nothing of the executors. A batched chunk goes through one
:func:`~armtrack.simulation.simulate_batch` call (one thread: the workers are the parallelism);
any other chunk runs :meth:`Experiment.simulate` once per run.

Each worker process keeps the last experiments it built (robot loaded, reference built) in
:data:`_CACHE`; a run that differs from one already built only in its gains and initial state
is derived from it (:func:`dataclasses.replace`, which validates again), so a worker loads each
robot once. In a batch each run's controller and observer are built by the registry from the
experiment's parts with the run's own gains (K1 ``"mdiag:s"`` at the run's own q0), and runs
sharing an initial state share one experiment.

A row holds ``run_id``, the axis values, ``seed``, ``status`` (``ok``, ``diverged`` or
``error``), ``message``, ``diverged_at`` (s), the metrics of
:class:`~armtrack.simulation.result.Metrics` over t ≥ the experiment's settle time,
``peak_torque[joint]`` (N·m) per joint, ``wall_time_s`` and ``chunk``. Metrics of a run that
did not finish are NaN.
"""

from __future__ import annotations

import dataclasses
import json
import time
import traceback
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from armtrack.errors import ArmtrackError, DivergenceError
from armtrack.experiment import Experiment, experiment_from_dict, resolve_gain
from armtrack.io.formats import spacing
from armtrack.study.spec import PER_RUN_SECTIONS, Chunk, Run

#: scalar metrics of a row, in column order
METRIC_COLUMNS = ("max_tracking_error", "rms_tracking_error", "max_velocity_error", "convergence_rate")
#: experiments kept per worker process
CACHE_SIZE = 8
_CACHE: OrderedDict[tuple[str, str], Experiment] = OrderedDict()


@dataclass
class ChunkResult:
    """What a task sends back: its rows and (``save_series``) each run's wide table by run id."""

    chunk_id: int
    rows: list[dict[str, Any]]
    series: dict[int, Any] = field(default_factory=dict)
    wall_time_s: float = 0.0
    robot_seconds: float = 0.0


def run_chunk(chunk: Chunk, base_dir: str, record_dt: float | None = None, save_series: bool = False) -> ChunkResult:
    """Simulate the runs of ``chunk``; never raises for a bad run (it becomes an ``error`` row)."""
    tick = time.perf_counter()
    built: list[tuple[Run, Experiment, Any]] = []
    rows: dict[int, dict[str, Any]] = {}
    per_run = ("gains",) if chunk.batched else PER_RUN_SECTIONS
    for run in chunk.runs:
        try:
            exp = _experiment(run, Path(base_dir), per_run)
            built.append((run, exp, _gains(exp, run.tables) if chunk.batched else None))
        except ArmtrackError as exc:
            rows[run.run_id] = _row(run, chunk, "error", f"{type(exc).__name__}: {exc}")
    out = ChunkResult(chunk.chunk_id, [])
    if built:
        simulate = _batched if chunk.batched else _serial
        try:
            simulate(built, chunk, record_dt, save_series, rows, out)
        except Exception as exc:  # an unexpected failure of the whole chunk: report it in every row
            message = f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=3)}"
            for run, *_ in built:
                rows[run.run_id] = _row(run, chunk, "error", message)
    out.rows = [rows[r.run_id] for r in chunk.runs]
    out.wall_time_s = time.perf_counter() - tick
    return out


def _experiment(run: Run, base_dir: Path, per_run: tuple[str, ...] = PER_RUN_SECTIONS) -> Experiment:
    """The run's experiment, its robot and reference taken from the worker's cache when a run
    differing only in the sections ``per_run`` was built before (then validated again by
    :func:`dataclasses.replace` with this run's gains and initial state)."""
    key = (str(base_dir), _shared_key(run.tables, per_run))
    cached = _CACHE.get(key)
    if cached is not None:
        _CACHE.move_to_end(key)
        if per_run != PER_RUN_SECTIONS:
            return cached
    group = (str(base_dir), _shared_key(run.tables, PER_RUN_SECTIONS))
    sibling = _CACHE.get(group)
    if sibling is None:
        exp = experiment_from_dict(run.tables, base_dir=base_dir, source=f"run {run.run_id}")
    else:
        init = run.tables.get("initial_state", {})
        exp = dataclasses.replace(
            sibling,
            gains=run.tables.get("gains", {}),
            q0=init.get("q0", "reference"),
            v0=init.get("v0", "zero"),
            q_hat0=init.get("q_hat0", "q0"),
            source=f"run {run.run_id}",
        )
    for k in {key, group}:
        _CACHE.setdefault(k, exp)
    while len(_CACHE) > CACHE_SIZE:
        _CACHE.popitem(last=False)
    return exp


def _shared_key(tables: dict[str, Any], per_run: tuple[str, ...]) -> str:
    return json.dumps({k: v for k, v in tables.items() if k not in per_run}, sort_keys=True, default=str)


def _gains(exp: Experiment, tables: dict[str, Any]) -> tuple[Any, Any]:
    """The controller and observer of a batched run, built by the registry from the
    experiment's parts and the run's own ``[gains]`` (``"mdiag:s"`` at the run's q0, on the
    controller's model), as :meth:`Experiment.parts` builds them."""
    given = tables.get("gains", {})
    q0 = exp.initial_state().q
    model = exp.controller_model  # the controller's own model (the plant's, unless [model] says otherwise)

    def gain(name: str, value: Any, mass_scaled: bool):
        return resolve_gain(name, value, model, q0, mass_scaled=mass_scaled)

    run = {"rate": exp.rate, "discretization": exp.discretization}
    comps = exp.components
    return comps.build_controller(model, given, gain, run), comps.build_observer(model, given, gain, run)


def _batched(built, chunk: Chunk, record_dt, save_series: bool, rows: dict, out: ChunkResult) -> None:
    from armtrack.simulation.batch import simulate_batch

    exp0 = built[0][1]
    parts = [p for _, _, p in built]
    states = [exp.initial_state() for _, exp, _ in built]
    tick = time.perf_counter()
    res = simulate_batch(
        exp0.robot,
        exp0.trajectory,
        q0s=np.array([s.q for s in states]),
        v0s=np.array([s.v for s in states]),
        q_hat0s=np.array([s.q_hat for s in states]),
        controllers=[c for c, _ in parts],
        observers=[o for _, o in parts],
        t_final=exp0.t_final,
        rate=exp0.rate,
        output_dt=None if record_dt is None else spacing(record_dt, exp0.rate),  # a whole number of periods
        discretization=exp0.discretization,
        substeps=exp0.substeps,
        plant=exp0.parts()["plant"],  # the plant the file describes, as a serial run's (the URDF's by default)
        num_threads=1,
    )
    wall = (time.perf_counter() - tick) / len(built)
    out.robot_seconds += res.robot_seconds
    for i, (run, exp, _) in enumerate(built):
        result = res.run(i)
        if res.diverged[i]:
            joint = res.diverged_joint[i]
            msg = f"diverged at t = {res.diverged_at[i]:.6g} s" + (f" (joint {joint})" if joint else "")
            rows[run.run_id] = _row(run, chunk, "diverged", msg, diverged_at=float(res.diverged_at[i]), wall=wall)
        else:
            rows[run.run_id] = _row(run, chunk, "ok", "", result=result, settle=exp.metrics_from, wall=wall)
        if save_series:
            out.series[run.run_id] = result.to_pandas()


def _serial(built, chunk: Chunk, record_dt, save_series: bool, rows: dict, out: ChunkResult) -> None:
    for run, exp, _ in built:
        tick = time.perf_counter()
        try:
            result = exp.simulate()
        except DivergenceError as exc:
            wall = time.perf_counter() - tick
            rows[run.run_id] = _row(run, chunk, "diverged", str(exc).split("\n")[0], diverged_at=exc.time, wall=wall)
            out.robot_seconds += float(exc.time)
            if save_series and exc.partial is not None:
                out.series[run.run_id] = exc.partial.to_pandas()
            continue
        except ArmtrackError as exc:
            rows[run.run_id] = _row(run, chunk, "error", f"{type(exc).__name__}: {exc}")
            continue
        wall = time.perf_counter() - tick
        if record_dt is not None:  # about record_dt apart: the nearest whole number of sample periods
            result = result.thinned(record_dt, exp.rate if exp.mode == "sampled" else None)
        out.robot_seconds += exp.t_final
        rows[run.run_id] = _row(run, chunk, "ok", "", result=result, settle=exp.metrics_from, wall=wall)
        if save_series:
            out.series[run.run_id] = result.to_pandas()


def _row(
    run: Run,
    chunk: Chunk,
    status: str,
    message: str,
    *,
    result: Any = None,
    settle: float = 0.0,
    diverged_at: float = float("nan"),
    wall: float = float("nan"),
) -> dict[str, Any]:
    row: dict[str, Any] = {"run_id": run.run_id, **run.point, "seed": run.seed, "status": status,
                           "message": message, "diverged_at": float(diverged_at)}  # fmt: skip
    if result is not None:
        m = result.metrics(settle)
        row.update({k: float(getattr(m, k)) for k in METRIC_COLUMNS})
        row.update({f"peak_torque[{j}]": float(v) for j, v in m.peak_torque.items()})
    else:
        row.update(dict.fromkeys(METRIC_COLUMNS, float("nan")))
    row["wall_time_s"] = float(wall)
    row["chunk"] = chunk.chunk_id
    return row
