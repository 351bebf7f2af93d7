"""Timing helpers shared by every measurement of ``armtrack bench``: one timed call, two calls
timed alternately, medians with their spread, and where the numbers were measured."""

from __future__ import annotations

import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin


def stats(values: list[float], key: str) -> dict[str, float]:
    """``{key: median, key_min: min, key_max: max}``."""
    return {key: float(statistics.median(values)), f"{key}_min": float(min(values)), f"{key}_max": float(max(values))}


def timed(fn: Callable[[], object]) -> tuple[float, object]:
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def interleaved(a: Callable[[], object], b: Callable[[], object], repeats: int):
    """``(times of a, times of b, their ratios, a's last result, b's last result)`` over
    ``repeats`` rounds, alternating which of the two goes first."""
    t_a, t_b, ratios = [], [], []
    res_a = res_b = None
    for i in range(repeats):
        if i % 2:
            (da, res_a), (db, res_b) = timed(a), timed(b)
        else:
            (db, res_b), (da, res_a) = timed(b), timed(a)
        t_a.append(da)
        t_b.append(db)
        ratios.append(da / db)
    return t_a, t_b, ratios, res_a, res_b


def cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        return os.cpu_count() or 1


def machine() -> dict[str, Any]:
    """Where the numbers were measured."""
    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:  # pragma: no cover - not on Linux
        pass
    from armtrack._version import __version__

    return {
        "cpu": cpu,
        "cores": cores(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pinocchio": pin.__version__,
        "armtrack": __version__,
    }
