"""A comparison study: which runs, how the tuned column is chosen, and the rows it reports.

Two columns per robot × scheme × scenario (``tuning`` in the rows):

* ``same_bandwidth`` — ω = :data:`~armtrack.compare.schemes.SAME_BANDWIDTH` (30 rad/s);
* ``tuned`` — ω from :data:`~armtrack.compare.schemes.BANDWIDTH_GRID` with the lowest RMS
  error on the robot's *tuning* reference (diverged runs excluded; ties to the lower ω),
  then scored on the *evaluation* reference. A scheme without an ω (true velocity, backward
  difference) has one run, reported in both columns.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from armtrack._validation import did_you_mean
from armtrack.compare.robots import CASES
from armtrack.compare.runner import Task, run_all
from armtrack.compare.scenarios import PRESETS, Scenario
from armtrack.compare.schemes import BANDWIDTH_GRID, SAME_BANDWIDTH, SCHEMES, resolve_schemes
from armtrack.errors import ConfigError, UnknownNameError

DEFAULT_ROBOTS = ("paper_arm", "panda")


@dataclass(frozen=True)
class Study:
    """What to compare. ``grid``: the tuned column's ω values (rad/s)."""

    robots: tuple[str, ...] = DEFAULT_ROBOTS
    schemes: tuple[str, ...] = tuple(SCHEMES)
    scenarios: tuple[Scenario, ...] = tuple(PRESETS.values())
    same_bandwidth: float = SAME_BANDWIDTH
    grid: tuple[float, ...] = BANDWIDTH_GRID
    workers: int | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for r in self.robots:
            robot_case_name(r)
        resolve_schemes(self.schemes)
        bad = [s for s in self.scenarios if not isinstance(s, Scenario)]
        if bad or not self.scenarios:
            raise ConfigError(f"Study: scenarios must be a non-empty sequence of Scenario objects, got {bad or '()'}")
        for name, values in (("same_bandwidth", (self.same_bandwidth,)), ("grid", self.grid)):
            if not values or not all(isinstance(w, (int, float)) and 0 < w < float("inf") for w in values):
                raise ConfigError(f"Study: {name} must be positive bandwidths in rad/s, got {values!r}")
        if self.workers is not None and (
            isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 1
        ):
            raise ConfigError(f"Study: workers must be a whole number ≥ 1 or None, got {self.workers!r}")


def run_study(study: Study, progress: Callable[[float], None] | None = None) -> list[dict]:
    """Run the study; return one row per robot × scheme × scenario × column (plus a
    ``tuning_runs`` list on each tuned row: the grid's scores on the tuning reference)."""
    first: list[Task] = []
    for robot in study.robots:
        for name in study.schemes:
            for scen in study.scenarios:
                first.append(Task(robot, name, scen, study.same_bandwidth))
                if SCHEMES[name].tunable:
                    first.extend(Task(robot, name, scen, w, "tuning") for w in study.grid)
    n_first = len(first)
    # the second phase has at most one run per tunable cell; scale the bar by the first
    share = n_first / (n_first + sum(1 for t in first if t.role == "tuning") / len(study.grid))

    def first_progress(f: float) -> None:
        if progress:
            progress(share * f)

    done = dict(
        zip((_key(t) for t in first), run_all(first, workers=study.workers, progress=first_progress), strict=True)
    )
    second: list[Task] = []
    choice: dict[tuple, float] = {}
    for robot in study.robots:
        for name in study.schemes:
            if not SCHEMES[name].tunable:
                continue
            for scen in study.scenarios:
                best = _best(done, robot, name, scen.name, study.grid)
                choice[(robot, name, scen.name)] = best
                if best is not None and best != study.same_bandwidth:
                    second.append(Task(robot, name, scen, best))

    def second_progress(f: float) -> None:
        if progress:
            progress(share + (1 - share) * f)

    done.update(
        zip((_key(t) for t in second), run_all(second, workers=study.workers, progress=second_progress), strict=True)
    )
    if progress:
        progress(1.0)
    rows = []
    for robot in study.robots:
        for name in study.schemes:
            for scen in study.scenarios:
                same = done[(robot, name, scen.name, study.same_bandwidth, "evaluation")]
                rows.append({**same, "tuning": "same_bandwidth"})
                if not SCHEMES[name].tunable or same["status"] in ("n/a", "refused"):
                    rows.append({**same, "tuning": "tuned"})
                    continue
                tuning_runs = [_score(done[(robot, name, scen.name, w, "tuning")]) for w in study.grid]
                best = choice[(robot, name, scen.name)]
                if best is None:  # every tuning run failed: report the same-bandwidth run, flagged
                    rows.append(
                        {**same, "tuning": "tuned", "note": "every tuning run diverged", "tuning_runs": tuning_runs}
                    )
                    continue
                rows.append(
                    {
                        **done[(robot, name, scen.name, best, "evaluation")],
                        "tuning": "tuned",
                        "tuning_runs": tuning_runs,
                    }
                )
    return rows


def robot_case_name(name: str) -> str:
    """``name`` if it is a built-in robot case, else :class:`UnknownNameError` with the closest."""
    if name not in CASES:
        raise UnknownNameError(f"unknown robot '{name}'{did_you_mean(name, CASES)}; compare knows: {', '.join(CASES)}")
    return name


def _key(t: Task) -> tuple:
    return (t.robot, t.scheme, t.scenario.name, t.bandwidth, t.role)


def _score(row: dict) -> dict:
    return {"bandwidth": row["bandwidth"], "status": row["status"], "rms_error": row.get("rms_error")}


def _best(done: dict, robot: str, scheme: str, scenario: str, grid: Sequence[float]) -> float | None:
    scored = [
        (done[(robot, scheme, scenario, w, "tuning")].get("rms_error", float("inf")), w)
        for w in grid
        if done[(robot, scheme, scenario, w, "tuning")]["status"] == "ok"
    ]
    scored = [(e, w) for e, w in scored if e == e and e < float("inf")]
    return min(scored)[1] if scored else None
