"""One JSON encoding for every file armtrack writes, one rule for NaN and infinities, one CSV spacing."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from armtrack import experiment
from armtrack.cli import paper
from armtrack.io import formats
from armtrack.io.formats import CSV_DT, dumps, jsonable


def test_nan_is_null_and_infinities_are_named() -> None:
    data = {"rate": float("nan"), "bound": np.inf, "floor": -math.inf, "x": np.float32(0.5), "n": np.int64(3)}
    assert jsonable(data) == {"rate": None, "bound": "inf", "floor": "-inf", "x": 0.5, "n": 3}
    text = dumps({"a": np.array([1.0, np.inf, np.nan]), "p": Path("out"), "ok": np.bool_(True)})
    assert json.loads(text) == {"a": [1.0, "inf", None], "p": "out", "ok": True}
    assert "Infinity" not in text and "NaN" not in text  # strict JSON


def test_every_writer_uses_the_one_encoder_and_spacing() -> None:
    assert experiment.CSV_DT is paper.CSV_DT is formats.CSV_DT == CSV_DT == 0.01
    assert experiment.writing.jsonable is paper.jsonable is jsonable
