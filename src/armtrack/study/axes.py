"""Axes of a parameter study and the points drawn from them.

An axis is one experiment key, named by its dotted path (``"simulation.rate"``,
``"gains.K1"``, ``"trajectory.amplitude"``), and the values it takes::

    "simulation.rate" = [250, 500, 1000]          # values, as written
    "gains.K1" = { values = [10, 30] }            # the same, spelled out
    "gains.K1" = { linspace = [a, b, n] }         # n values evenly spaced in [a, b]
    "gains.K1" = { logspace = [a, b, n] }         # n values 10**a … 10**b, evenly spaced in log

Points (one dict dotted key → value per run) are drawn by one of three methods:

* ``grid``: the Cartesian product, the first axis varying slowest;
* ``random``: ``n`` points, each coordinate drawn independently — uniformly in [a, b] for a
  linspace axis, uniformly in [a, b] of the exponent for a logspace axis, uniformly among the
  values of a values axis;
* ``lhs``: a Latin hypercube of ``n`` points: on every axis each of ``n`` equal strata holds
  exactly one point (a values axis: stratum i picks value ⌊i·k/n⌋ of its k values).

``random`` and ``lhs`` are seeded by the study's seed, so a study always draws the same points.
"""

from __future__ import annotations

import itertools
import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from armtrack._validation import did_you_mean
from armtrack.errors import ConfigError

METHODS = ("grid", "random", "lhs")
SPACINGS = ("values", "linspace", "logspace")
#: the most runs a study (and values an axis) may have: a study is held in memory whole, each
#: run at least a kB of tables (its point and its experiment), within 4 GiB; the study's own
#: estimate (:func:`armtrack.study.spec.check_study_size`) is finer
MAX_RUNS = 4 * 2**30 // 1024


@dataclass(frozen=True)
class Axis:
    """One swept key: its dotted path, its spacing and its values.

    Attributes:
        key: dotted path of the experiment key (``"section.key"``).
        spacing: ``"values"``, ``"linspace"`` or ``"logspace"``.
        values: the grid values (for linspace/logspace, the n points of the range).
        bounds: ``(a, b)`` of a linspace axis, or the exponents of a logspace axis; ``None``
            for a values axis.
    """

    key: str
    spacing: str
    values: tuple[Any, ...]
    bounds: tuple[float, float] | None = None

    @property
    def numeric(self) -> bool:
        """Every value is a real number (not a boolean): the table column is float64."""
        return all(_is_number(v) for v in self.values)

    def draw(self, u: np.ndarray) -> list[Any]:
        """The values at the unit-interval coordinates ``u`` ``(n,)`` (random and lhs methods)."""
        if self.spacing == "values":
            k = len(self.values)
            return [self.values[min(int(x * k), k - 1)] for x in u]
        a, b = self.bounds  # type: ignore[misc]
        x = a + (b - a) * u
        return [float(v) for v in (10.0**x if self.spacing == "logspace" else x)]


def parse_axes(table: object) -> tuple[Axis, ...]:
    """The axes of a ``[sweep.axes]`` table; nested tables (``simulation.rate = …`` without
    quotes) are read as dotted keys.

    Raises:
        ConfigError: an empty table, a spacing that is not values/linspace/logspace, a range
            that is not ``[a, b, n]`` numbers, an empty list of values.
    """
    if not isinstance(table, Mapping) or not table:
        raise ConfigError(
            f'[sweep.axes] must be a table of at least one axis, e.g. "simulation.rate" = [500, 1000]; got {table!r}'
        )
    return tuple(_parse_axis(key, spec) for key, spec in _flatten(table))


def _flatten(table: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    out: list[tuple[str, Any]] = []
    for key, spec in table.items():
        dotted = f"{prefix}{key}"
        if isinstance(spec, Mapping) and not (set(spec) & set(SPACINGS)):
            typo = next((k for k in spec if did_you_mean(k, SPACINGS)), None)
            if typo is not None:  # {valus = [...]} is a misspelt axis, not a table of axes
                raise ConfigError(
                    f"[sweep.axes] '{dotted}': unknown key '{typo}'{did_you_mean(typo, SPACINGS)}; "
                    f"give exactly one of {', '.join(SPACINGS)}"
                )
            if not spec:
                raise ConfigError(f"[sweep.axes] '{dotted}': an empty table; give values = [...], linspace or logspace")
            out.extend(_flatten(spec, dotted + "."))
        else:
            out.append((dotted, spec))
    return out


def _parse_axis(key: str, spec: object) -> Axis:
    where = f"[sweep.axes] '{key}'"
    if isinstance(spec, list):
        spec = {"values": spec}
    if not isinstance(spec, Mapping):
        raise ConfigError(
            f"{where}: expected a list of values or a table {{values | linspace | logspace = ...}}, "
            f"got {type(spec).__name__} {spec!r}"
        )
    if len(spec) != 1 or next(iter(spec)) not in SPACINGS:
        bad = next((k for k in spec if k not in SPACINGS), None)
        hint = "" if bad is None else f"unknown key '{bad}'{did_you_mean(bad, SPACINGS)}; "
        raise ConfigError(f"{where}: {hint}give exactly one of {', '.join(SPACINGS)}, got {dict(spec)!r}")
    spacing, arg = next(iter(spec.items()))
    if spacing == "values":
        if not isinstance(arg, list) or not arg:
            raise ConfigError(f"{where}: values must be a non-empty list, got {arg!r}")
        return Axis(key, "values", tuple(arg))
    if not (isinstance(arg, list) and len(arg) == 3 and all(_is_number(x) for x in arg)):
        raise ConfigError(f"{where}: {spacing} must be [a, b, n] (numbers, n a count), got {arg!r}")
    a, b, n = float(arg[0]), float(arg[1]), arg[2]
    if not (np.isfinite(a) and np.isfinite(b)):
        raise ConfigError(f"{where}: {spacing} bounds must be finite, got {arg!r}")
    if not np.isfinite(n) or int(n) != n or n < 1:
        raise ConfigError(f"{where}: {spacing} = [a, b, n] needs n a whole number ≥ 1, got n = {n!r}")
    if n > MAX_RUNS:
        raise ConfigError(
            f"{where}: {spacing} n = {n:.4g} values; a study holds at most {MAX_RUNS} runs (each keeps its tables "
            f"in memory): give n ≤ {MAX_RUNS}, or split the study"
        )
    grid = np.linspace(a, b, int(n))
    values = 10.0**grid if spacing == "logspace" else grid
    return Axis(key, spacing, tuple(float(v) for v in values), (a, b))


def draw_points(axes: Sequence[Axis], method: str, *, n: int | None = None, seed: int = 0) -> list[dict[str, Any]]:
    """The study's points, one dict ``{dotted key: value}`` per run, in run order.

    Raises:
        ConfigError: an unknown method, ``n`` given for a grid or missing for random/lhs.
    """
    if method not in METHODS:
        raise ConfigError(
            f"[sweep] method: unknown '{method}'{did_you_mean(method, METHODS)}; valid: {', '.join(METHODS)}"
        )
    keys = [a.key for a in axes]
    if method == "grid":
        if n is not None:
            raise ConfigError('[sweep] n applies to method = "random" or "lhs"; a grid has the product of its axes')
        size = math.prod(len(a.values) for a in axes)
        if size > MAX_RUNS:
            counts = " × ".join(str(len(a.values)) for a in axes)
            raise ConfigError(
                f"[sweep] the grid has {counts} = {size:.4g} runs; a study holds at most {MAX_RUNS} (each keeps its "
                'tables in memory): use fewer values per axis, method = "random" or "lhs" with n ≤ '
                f"{MAX_RUNS}, or split the study"
            )
        return [dict(zip(keys, combo, strict=True)) for combo in itertools.product(*(a.values for a in axes))]
    if n is None:
        raise ConfigError(f'[sweep] method = "{method}" needs n, the number of runs (e.g. n = 1000)')
    if n > MAX_RUNS:
        raise ConfigError(
            f"[sweep] n = {n} runs; a study holds at most {MAX_RUNS} (each keeps its tables in memory): give "
            f"n ≤ {MAX_RUNS}, or split the study"
        )
    rng = np.random.default_rng(seed)
    if method == "random":
        u = rng.random((len(axes), n))
    else:  # one point per stratum on every axis, strata shuffled independently per axis
        u = np.stack([(rng.permutation(n) + rng.random(n)) / n for _ in axes])
    columns = [axis.draw(u[i]) for i, axis in enumerate(axes)]
    return [dict(zip(keys, row, strict=True)) for row in zip(*columns, strict=True)]


def run_seed(study_seed: int, run_id: int) -> int:
    """The seed of run ``run_id``: a function of the study's seed and the run only, never of the
    worker or of the order runs are executed in (uint32 from :class:`numpy.random.SeedSequence`)."""
    return int(np.random.SeedSequence([int(study_seed), int(run_id)]).generate_state(1)[0])


def _is_number(x: object) -> bool:
    return isinstance(x, numbers.Real) and not isinstance(x, bool)
