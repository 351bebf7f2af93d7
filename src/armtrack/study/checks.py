"""What a study is refused for before anything runs, beyond its experiment's own checks: a
size that cannot fit in memory, and a ``record_dt`` its runs cannot be recorded at.

Both are arithmetic on the study's axes and points (well under a second for the largest study
accepted), run before any experiment is simulated.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

from armtrack.errors import ConfigError
from armtrack.experiment import Experiment
from armtrack.simulation._validate import CONTINUOUS_OUTPUT_DT, MEMORY_LIMIT
from armtrack.study.axes import Axis


def check_study_size(experiment: Mapping[str, Any], axes: Sequence[Axis], method: str, n: object) -> None:
    """Refuse a study whose runs would not fit in memory, before any is made: each run keeps
    its point and a copy of the experiment's tables, about 4 × (its JSON size + 100 bytes per
    axis) (measured: 1.8 kB for the Panda example's 0.5 kB experiment), against the memory
    limit of a single run (:data:`armtrack.simulation._validate.MEMORY_LIMIT`).

    Raises:
        ConfigError: with the number of runs, the estimate, the limit and how many would fit.
    """
    if method == "grid":
        runs = math.prod(len(a.values) for a in axes)
    elif isinstance(n, int) and not isinstance(n, bool):
        runs = n
    else:
        return  # draw_points refuses it
    per_run = 4 * (len(json.dumps(experiment, default=str)) + 100 * len(axes))
    if runs * per_run > MEMORY_LIMIT:
        fits = MEMORY_LIMIT // per_run
        raise ConfigError(
            f"[sweep] {runs:.4g} runs of about {per_run / 1024:.3g} kB each (the point and a copy of the experiment's "
            f"tables) need {runs * per_run / 2**30:.3g} GiB, more than the {MEMORY_LIMIT / 2**30:g} GiB a study may "
            f"hold: at most {fits} runs fit; use fewer values per axis (or a smaller n), or split the study"
        )


def check_record_dt(
    record_dt: float | None, experiment: Mapping[str, Any], points: Sequence[Mapping[str, Any]]
) -> None:
    """Refuse a ``[sweep] record_dt`` the runs cannot be recorded at, before any run: it must be
    finite, at most every run's ``t_final``, and at least half of every sampled run's period
    1/rate (of the 1 ms output spacing of a continuous run). A run records on its own sample
    grid, every round(record_dt · rate) periods, so record_dt need not divide the period (any
    sample rate: 125, 250, 1236 Hz).

    Raises:
        ConfigError: naming the value, the run setting it does not fit and a value that does.
    """
    dt = record_dt
    if dt is None:
        return
    fields = {f.name: f.default for f in dataclasses.fields(Experiment)}
    sim = experiment.get("simulation", {}) if isinstance(experiment.get("simulation"), dict) else {}
    keys = ("mode", "rate", "t_final")
    combos = {tuple(p.get(f"simulation.{k}", sim.get(k, fields[k])) for k in keys) for p in points}
    steps = {(1.0 / float(rate) if mode == "sampled" else CONTINUOUS_OUTPUT_DT, mode, float(t_final))
             for mode, rate, t_final in combos}  # fmt: skip
    for step, mode, t_final in sorted(steps):
        if dt > t_final:
            raise ConfigError(f"[sweep] record_dt = {dt:g} s is longer than a run (t_final = {t_final:g} s)")
        if round(dt / step) < 1:
            what = (f"the sample period 1/{1 / step:g} Hz = {step:g} s" if mode == "sampled"
                    else f"the {step:g} s spacing of a continuous run's samples")  # fmt: skip
            longest = max(s for s, _, _ in steps)
            raise ConfigError(
                f"[sweep] record_dt = {dt:g} s is shorter than {what}: a run records on its sample grid, "
                f"so give at least one period of every run (e.g. record_dt = {longest:g})"
            )


__all__ = ["check_record_dt", "check_study_size"]
