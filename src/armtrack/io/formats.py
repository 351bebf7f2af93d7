"""The formats of the files armtrack writes, defined once (where they may be written: ``_outputs``).

* :data:`CSV_DT` — the spacing (s) of the rows of every ``*.csv`` time series armtrack writes
  (``armtrack paper``, ``track``, ``run``); the simulation itself may run finer.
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


__all__ = ["CSV_DT", "dumps", "jsonable"]
