"""The stability boundary a study's sampled-loop check predicts, to overlay on its heat map.

For a study with the sampling rate as one axis (``simulation.rate``) and any other key as the
second, the predicted boundary is, for each value v of the second axis, the smallest stable
rate of the loop linearised about its reference (the sampled-loop check,
:func:`armtrack.analysis.sampled_loop_check`: the spectral radius ρ of the one-period map
J(t, h) at five instants of the run, and the largest period h_max with ρ < 1):

    rate_min(v) = 1 / h_max(v)    (Hz)

computed on the experiment of the first run with that value (its plant, controller, observer,
reference and substeps; a sensor or actuator stage is not part of the linearisation).
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import numpy as np

from armtrack.errors import ArmtrackError

#: the axis key of the sampling rate
RATE_KEY = "simulation.rate"

_log = logging.getLogger(__name__)


def predicted_rates(out_dir: str | Path, other: str) -> dict[Any, float]:
    """``{value of axis other: smallest stable rate (Hz)}`` for the study stored in ``out_dir``
    (``study.json``); ``inf`` where no period is stable, ``0`` where every period up to 1 s is.
    A value whose check cannot be made (a part without a linearisation) is left out, with a note."""
    from armtrack.simulation.stability import check_loop
    from armtrack.study.spec import study_from_dict

    meta = json.loads(Path(out_dir, "study.json").read_text(encoding="utf-8"))
    tables = meta["study"]
    sweep = {k: v for k, v in tables["sweep"].items() if v is not None}  # JSON null: a key the file left out
    study = study_from_dict({**tables["experiment"], "sweep": sweep}, base_dir=tables["base_dir"], source=str(out_dir))
    first: dict[Any, Any] = {}
    for i, point in enumerate(study.points):
        first.setdefault(_hashable(point.get(other)), i)
    rates: dict[Any, float] = {}
    for value, run_id in first.items():
        exp = study.experiment_of(study.run(run_id))
        parts = exp.parts()
        try:
            check = check_loop(
                exp.robot, parts["controller"], parts["observer"], exp.trajectory, exp.rate,
                t_final=exp.t_final, substeps=exp.substeps, plant=parts["plant"],
            )  # fmt: skip
        except ArmtrackError as exc:
            _log.info("predicted boundary: no sampled-loop check at %s = %s: %s", other, value, exc)
            continue
        rates[value] = float(check.rate_min) if check.rate_min is not None else float("nan")
    return rates


def _hashable(value: Any) -> Any:
    return tuple(value) if isinstance(value, list) else value


def boundary_positions(levels: list[Any], rates: list[float]) -> np.ndarray:
    """Where each rate falls on a heat map axis whose ticks are ``levels`` (rates, Hz) at
    positions 0, 1, …: linear in log(rate) between neighbouring ticks, extended beyond the ends
    with the spacing of the nearest two; NaN for a rate that is not finite and positive."""
    logs = np.log(np.asarray(levels, dtype=float))
    out = np.full(len(rates), np.nan)
    for k, r in enumerate(rates):
        if not (np.isfinite(r) and r > 0):
            continue
        x = np.log(r)
        if len(logs) == 1:
            out[k] = 0.0
            continue
        i = int(np.clip(np.searchsorted(logs, x) - 1, 0, len(logs) - 2))
        out[k] = i + (x - logs[i]) / (logs[i + 1] - logs[i])
    return out


__all__ = ["RATE_KEY", "boundary_positions", "predicted_rates"]
