"""A comparison: which runs, how the tuned column is chosen, where the runs go, and the rows it
reports.

Two columns per robot × scheme × scenario (``tuning`` in the rows):

* ``same_bandwidth`` — ω = :data:`~armtrack.compare.schemes.SAME_BANDWIDTH` (30 rad/s);
* ``tuned`` — ω from :data:`~armtrack.compare.schemes.BANDWIDTH_GRID` with the lowest RMS
  error on the robot's *tuning* reference (diverged runs excluded; ties to the lower ω),
  then scored on the *evaluation* reference; both runs start from rest at the same offset
  from their reference (:class:`~armtrack.compare.robots.RobotCase` ``start_offset``). A
  scheme without an ω (true velocity, backward difference) has one run, reported in both
  columns.

The runs go to the study executors (:mod:`armtrack.simulation.executors`: local processes or
a Dask cluster) in two phases, one pool for both: first every same-bandwidth run and the
tuning runs (one lockstep batch per cell in a sampled loop: its grid of ω), then the tuned
column's evaluation runs. Every evaluation run is a single run; the numbers do not depend on
the executor or the number of workers.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from armtrack._validation import did_you_mean, integer
from armtrack.compare.robots import CASES, SIZE
from armtrack.compare.runner import Task, run_chunk
from armtrack.compare.scenarios import PRESETS, Scenario
from armtrack.compare.schemes import BANDWIDTH_GRID, SAME_BANDWIDTH, SCHEMES, Scheme, resolve_schemes
from armtrack.errors import ConfigError, UnknownNameError
from armtrack.simulation.executors import EXECUTORS, make_executor

DEFAULT_ROBOTS = ("paper_arm", "panda")

Chunk = tuple[Task, ...]


@dataclass(frozen=True)
class Comparison:
    """What to compare and where it runs.

    Attributes:
        robots: robot cases (:data:`~armtrack.compare.robots.CASES`).
        schemes: :class:`Scheme` objects or names of :data:`SCHEMES` (held as schemes).
        scenarios: :class:`Scenario` objects.
        same_bandwidth: the same-bandwidth column's ω (rad/s).
        grid: the tuned column's ω values (rad/s).
        executor: ``"local"`` (processes) or ``"dask"``.
        workers: processes (local: default every core; 1 runs in this process) or the size of
            a local Dask cluster; None with ``scheduler``.
        scheduler: address of a running Dask scheduler (``tcp://host:8786``).
        plant: a plant table over every scenario's own (e.g. ``{"type": "mujoco"}``).
        base_dir: folder the tables' files (a ``[model]`` URDF) are relative to.
        meta: copied to ``comparison.json``.
    """

    robots: tuple[str, ...] = DEFAULT_ROBOTS
    schemes: tuple[Scheme | str, ...] = tuple(SCHEMES)
    scenarios: tuple[Scenario, ...] = tuple(PRESETS.values())
    same_bandwidth: float = SAME_BANDWIDTH
    grid: tuple[float, ...] = BANDWIDTH_GRID
    workers: int | None = None
    executor: str = "local"
    scheduler: str | None = None
    plant: Mapping[str, Any] = field(default_factory=dict)
    base_dir: str = "."
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for r in self.robots:
            robot_case_name(r)
        names = [s for s in self.schemes if isinstance(s, str)]
        known = {s.name: s for s in resolve_schemes(names)}
        schemes = tuple(known[s] if isinstance(s, str) else s for s in self.schemes)
        if not schemes or not all(isinstance(s, Scheme) for s in schemes):
            raise ConfigError(f"Comparison: schemes must be scheme names or Scheme objects, got {self.schemes!r}")
        object.__setattr__(self, "schemes", schemes)
        bad = [s for s in self.scenarios if not isinstance(s, Scenario)]
        if bad or not self.scenarios:
            raise ConfigError(
                f"Comparison: scenarios must be a non-empty sequence of Scenario objects, got {bad or '()'}"
            )
        for what, items in (("schemes", self.scheme_names), ("scenarios", [s.name for s in self.scenarios])):
            twice = sorted({n for n in items if list(items).count(n) > 1})
            if twice:
                raise ConfigError(f"Comparison: {what} {twice} are given twice; give each once")
        for name, values in (("same_bandwidth", (self.same_bandwidth,)), ("grid", self.grid)):
            if not values or not all(isinstance(w, (int, float)) and 0 < w < float("inf") for w in values):
                raise ConfigError(f"Comparison: {name} must be positive bandwidths in rad/s, got {values!r}")
        if self.workers is not None:
            integer(
                self.workers,
                "Comparison: workers",
                minimum=1,
                expected="a whole number ≥ 1 or None",
                whole_floats=False,
            )
        if self.executor not in EXECUTORS:
            raise ConfigError(f"Comparison: executor must be one of {', '.join(EXECUTORS)}, got {self.executor!r}")
        if self.scheduler is not None:
            make_executor(self.executor, workers=self.workers, scheduler=self.scheduler)  # the contradictions
        _check_plant(self.plant)

    @property
    def scheme_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.schemes)  # type: ignore[union-attr]

    def task(self, robot: str, scheme: Scheme, scenario: Scenario, w: float, role: str = "evaluation") -> Task:
        return Task(robot, scheme, scenario, w, role, plant=dict(self.plant), base_dir=self.base_dir)

    def describe(self) -> dict[str, Any]:
        """The comparison as ``comparison.json``'s meta records it."""
        return {
            "robots": list(self.robots),
            "schemes": list(self.scheme_names),
            "scheme_tables": [s.to_dict() for s in self.schemes],  # type: ignore[union-attr]
            "scenarios": [s.to_dict() for s in self.scenarios],
            "same_bandwidth": self.same_bandwidth,
            "grid": list(self.grid),
            "plant": dict(self.plant) or None,
            "executor": self.executor,
            "scheduler": self.scheduler,
        }


def _check_plant(plant: Mapping[str, Any]) -> None:
    if not isinstance(plant, Mapping):
        raise ConfigError(f"Comparison: plant must be a plant table, got {plant!r}")
    if plant:
        from armtrack.compare.scenarios import check_tables

        check_tables({"plant": plant}, "--plant")


def run_comparison(comparison: Comparison, progress: Callable[[float], None] | None = None) -> list[dict]:
    """Run the comparison; return one row per robot × scheme × scenario × column (plus a
    ``tuning_runs`` list on each tuned row: the grid's scores on the tuning reference)."""
    first = _first_phase(comparison)
    n_first = sum(len(c) for c in first)
    n_tuned = sum(1 for c in first for t in c if t.role == "tuning") / len(comparison.grid)
    share = n_first / (n_first + n_tuned)  # the second phase has at most one run per tunable cell
    with _session(comparison, max(len(first), 1)) as session:
        done = _run(session, first, lambda f: progress and progress(share * f))
        choice = _choices(comparison, done)
        retune = [(r, s, x, choice[(r, s.name, x.name)]) for r, s, x in _cells(comparison) if s.tunable]
        second = [(comparison.task(r, s, x, w),) for r, s, x, w in retune
                  if w is not None and w != comparison.same_bandwidth]  # fmt: skip
        done.update(_run(session, second, lambda f: progress and progress(share + (1 - share) * f)))
    if progress:
        progress(1.0)
    return _rows(comparison, done, choice)


def _cells(c: Comparison) -> list[tuple[str, Scheme, Scenario]]:
    """(robot, scheme, scenario) of every cell, in table order."""
    return [(r, s, x) for r in c.robots for s in c.schemes for x in c.scenarios]  # type: ignore[misc]


def _first_phase(c: Comparison) -> list[Chunk]:
    chunks: list[Chunk] = []
    for robot, scheme, scen in _cells(c):
        chunks.append((c.task(robot, scheme, scen, c.same_bandwidth),))
        if scheme.tunable:
            tuning = tuple(c.task(robot, scheme, scen, w, "tuning") for w in c.grid)
            chunks.extend([tuning] if scen.sampled else [(t,) for t in tuning])
    return chunks


def _session(c: Comparison, most: int):
    """The executor's session (one local worker: this process)."""
    return make_executor(c.executor, workers=c.workers, scheduler=c.scheduler).session(most)


def _run(session: Any, chunks: Sequence[Chunk], progress: Callable[[float], Any]) -> dict[tuple, dict]:
    """Every chunk on the session, costliest first; the rows by task key."""
    order = sorted(chunks, key=_cost, reverse=True)  # so that the pool does not end on one long chunk
    total, count = sum(len(c) for c in chunks), 0
    done: dict[tuple, dict] = {}
    if not order:
        return done
    for rows in session.map(run_chunk, order):
        done.update(rows)
        count += len(rows)
        progress(count / total)
    return done


def _cost(chunk: Chunk) -> float:
    """A rough relative cost, for scheduling only: joints × simulated time, continuous mode
    thrice, a batch's further runs a third of the first."""
    t = chunk[0]
    length = 2.0 if t.role == "tuning" else 5.0
    mode = 1.0 if t.scenario.sampled else 3.0
    return SIZE.get(t.robot, 7) * length * mode * (1 + (len(chunk) - 1) / 3)


def _choices(c: Comparison, done: dict[tuple, dict]) -> dict[tuple, float | None]:
    """(robot, scheme name, scenario name) → the tuned ω of every tunable cell (None: every
    tuning run failed)."""
    return {(r, s.name, x.name): _best(done, r, s.name, x.name, c.grid) for r, s, x in _cells(c) if s.tunable}


def _rows(c: Comparison, done: dict[tuple, dict], choice: dict[tuple, float | None]) -> list[dict]:
    rows = []
    for robot, scheme, scen in _cells(c):
        cell = (robot, scheme.name, scen.name)
        same = done[cell + (c.same_bandwidth, "evaluation")]  # noqa: RUF005 (mypy misreads (*cell, …) under a subscript)
        rows.append({**same, "tuning": "same_bandwidth"})
        if not scheme.tunable or same["status"] in ("n/a", "refused"):
            rows.append({**same, "tuning": "tuned"})
            continue
        tuning_runs = [_score(done[cell + (w, "tuning")]) for w in c.grid]  # noqa: RUF005
        best = choice[cell]
        if best is None:  # every tuning run failed: report the same-bandwidth run, flagged
            rows.append({**same, "tuning": "tuned", "note": "every tuning run diverged", "tuning_runs": tuning_runs})
            continue
        rows.append({**done[cell + (best, "evaluation")], "tuning": "tuned", "tuning_runs": tuning_runs})  # noqa: RUF005
    return rows


def robot_case_name(name: str) -> str:
    """``name`` if it is a built-in robot case, else :class:`UnknownNameError` with the closest."""
    if name not in CASES:
        raise UnknownNameError(f"unknown robot '{name}'{did_you_mean(name, CASES)}; compare knows: {', '.join(CASES)}")
    return name


def _score(row: dict) -> dict:
    return {"bandwidth": row["bandwidth"], "status": row["status"], "rms_error": row.get("rms_error")}


def _best(done: dict, robot: str, scheme: str, scenario: str, grid: Sequence[float]) -> float | None:
    runs = [done[(robot, scheme, scenario, w, "tuning")] for w in grid]
    scored = [(r.get("rms_error", float("inf")), w) for r, w in zip(runs, grid, strict=True) if r["status"] == "ok"]
    scored = [(e, w) for e, w in scored if e == e and e < float("inf")]
    return min(scored)[1] if scored else None


__all__ = ["DEFAULT_ROBOTS", "Comparison", "robot_case_name", "run_comparison"]
