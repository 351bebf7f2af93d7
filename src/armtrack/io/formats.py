"""The formats of the files armtrack writes, defined once (where they may be written: ``_outputs``).

* :data:`CSV_DT` — the spacing (s) of the rows of every ``*.csv`` time series armtrack writes
  (``armtrack paper``, ``track``, ``run``); the simulation itself may run finer. A sampled run
  whose period does not divide it (125, 250, 1236 Hz, …) is written on its own nearest grid
  instead: every m-th sample, m the whole number of periods nearest to CSV_DT
  (:func:`stride`); the spacing used is stated in ``summary.json`` (``csv_dt``).
* :func:`jsonable` / :func:`dumps` — the one JSON encoding, with one rule for numbers that JSON
  cannot hold: NaN (an undefined value, e.g. a rate that could not be fitted) becomes ``null``;
  +∞ and −∞ (a diverged error, an unbounded region) become the strings ``"inf"`` and
  ``"-inf"``, so that a reader can tell "unbounded" from "undefined". numpy scalars and arrays
  become Python numbers and lists, paths strings. The output is strict JSON (``allow_nan``
  is off), which every JSON reader accepts.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

#: spacing (s) of the rows of the CSV files armtrack writes
CSV_DT = 0.01


def stride(dt: float, rate: float | None) -> int | None:
    """How a series recorded every sample of a run at ``rate`` (Hz) is thinned to rows about
    ``dt`` (s) apart: ``None`` when ``dt`` is a whole number of periods (or the run is
    continuous, ``rate=None``) — then the rows are the exact grid 0, dt, 2 dt, … — else m ≥ 1,
    the whole number of periods nearest to ``dt`` (a tie goes to the finer grid): every m-th
    sample, m / rate apart. E.g. ``dt`` = 0.01 s: 1000 Hz → None, 125 Hz → 1 (8 ms),
    250 Hz → 2 (8 ms), 1236 Hz → 12 (9.709 ms)."""
    if rate is None:
        return None
    x = dt * rate
    if abs(x - round(x)) <= 1e-9 * max(1.0, abs(x)):
        return None
    return max(1, math.ceil(x - 0.5))


def spacing(dt: float, rate: float | None) -> float:
    """The spacing (s) of the rows :func:`stride` gives: ``dt`` itself, or m / rate."""
    m = stride(dt, rate)
    return dt if m is None else m / float(rate)  # type: ignore[arg-type]


def jsonable(x: Any) -> Any:
    """``x`` as plain JSON values (see the module docstring for NaN and ±∞)."""
    if isinstance(x, Mapping):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (float, np.floating)):
        if math.isnan(x):
            return None
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return float(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, Path):
        return str(x)
    return x


def dumps(x: Any, **kwargs: Any) -> str:
    """Strict JSON text of ``jsonable(x)`` (keyword arguments as :func:`json.dumps`, e.g. ``indent``)."""
    return json.dumps(jsonable(x), allow_nan=False, **kwargs)


__all__ = ["CSV_DT", "dumps", "jsonable", "spacing", "stride"]
