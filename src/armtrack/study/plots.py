"""Figures of a study's results table (draw only, compute nothing new).

* two axes on a grid: a heat map of one metric over (x, y), one cell per run; cells of runs
  that diverged are drawn grey and marked ×, runs with an error marked E;
* one axis: the metric against x (one line per combination of the other axes), diverged
  runs marked × on the bottom edge.

Values of an axis are placed at equal spacing with their values as tick labels, so a
logspace axis reads like a log axis. Metrics that are positive are coloured on a log scale.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from armtrack._validation import did_you_mean
from armtrack.errors import ConfigError, UnknownNameError


def _check_column(frame: Any, name: str, what: str) -> None:
    if name not in frame.columns:
        valid = [c for c in frame.columns if c not in ("message", "status", "chunk")]
        raise UnknownNameError(f"{what} '{name}' is not a column of the results{did_you_mean(name, valid)}; "
                               f"columns: {', '.join(valid)}")  # fmt: skip


def heat_map(frame: Any, x: str, y: str, metric: str, *, title: str = "", ax=None):
    """A heat map of ``metric`` over axes ``x`` and ``y``; returns the Axes."""
    from matplotlib.colors import LogNorm
    from matplotlib.figure import Figure

    for name, what in ((x, "--x"), (y, "--y"), (metric, "--metric")):
        _check_column(frame, name, what)
    xs, ys = _levels(frame[x]), _levels(frame[y])
    if frame.groupby([x, y]).size().max() > 1:
        raise ConfigError(
            f"more than one run per ({x}, {y}) cell: the study has other axes or random points; "
            "plot one axis (omit --y), or sweep a two-axis grid"
        )
    grid = np.full((len(ys), len(xs)), np.nan)
    status = np.full((len(ys), len(xs)), "", dtype=object)
    for _, row in frame.iterrows():
        i, j = ys.index(row[y]), xs.index(row[x])
        grid[i, j] = row[metric] if row["status"] == "ok" else np.nan
        status[i, j] = row["status"]
    if ax is None:
        ax = Figure(
            figsize=(1.0 + 0.7 * max(len(xs), 5), 1.2 + 0.5 * max(len(ys), 5)), layout="constrained"
        ).add_subplot()
    finite = grid[np.isfinite(grid)]
    log = finite.size > 0 and finite.min() > 0
    norm = LogNorm(finite.min(), finite.max()) if log and finite.max() > finite.min() else None
    cmap = _cmap()
    mesh = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto", cmap=cmap, norm=norm)
    ax.figure.colorbar(mesh, ax=ax, label=_metric_label(metric) + (", log scale" if norm is not None else ""))
    for (i, j), s in np.ndenumerate(status):
        if s in ("diverged", "error"):
            ax.text(j, i, "×" if s == "diverged" else "E", ha="center", va="center", fontsize=11, color="black")
    ax.set_xticks(range(len(xs)), [_label(v) for v in xs], rotation=45 if len(xs) > 6 else 0)
    ax.set_yticks(range(len(ys)), [_label(v) for v in ys])
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.set_title(title or f"{_metric_label(metric)}; grey ×: diverged, E: error")
    return ax


def line_plot(frame: Any, x: str, metric: str, *, title: str = "", ax=None):
    """``metric`` against axis ``x``, one line per combination of the other axes; returns the Axes."""
    from matplotlib.figure import Figure

    _check_column(frame, x, "--x")
    _check_column(frame, metric, "--metric")
    if ax is None:
        ax = Figure(figsize=(7.0, 4.0), layout="constrained").add_subplot()
    xs = _levels(frame[x])
    others = [c for c in _axis_columns(frame) if c != x]
    groups = frame.groupby(others, sort=True) if others else [((), frame)]
    values = frame.loc[frame["status"] == "ok", metric]
    log = len(values) and (values > 0).all()
    for key, part in groups:
        part = part.assign(_pos=[xs.index(v) for v in part[x]]).sort_values("_pos")
        ok = part["status"] == "ok"
        label = ", ".join(f"{k} = {_label(v)}" for k, v in zip(others, np.atleast_1d(key), strict=False)) or metric
        ax.plot(part["_pos"][ok], part[metric][ok], "o-", label=label)
        bad = part[~ok]
        if len(bad):
            ax.plot(bad["_pos"], np.zeros(len(bad)), "x", color="tab:red", transform=ax.get_xaxis_transform(),
                    clip_on=False, markersize=9)  # fmt: skip
    if log:
        ax.set_yscale("log")
    ax.set_xticks(range(len(xs)), [_label(v) for v in xs])
    ax.set_xlabel(x)
    ax.set_ylabel(_metric_label(metric))
    ax.set_title(title or f"{metric} against {x}; red ×: diverged")
    if others:
        ax.legend(fontsize=8)
    return ax


def _axis_columns(frame: Any) -> list[str]:
    cols = list(frame.columns)
    return cols[cols.index("run_id") + 1 : cols.index("seed")]


def _levels(column: Any) -> list[Any]:
    return sorted(column.unique().tolist(), key=lambda v: (isinstance(v, str), v))


def _label(v: Any) -> str:
    if isinstance(v, float):
        return str(int(v)) if v.is_integer() and abs(v) < 1e6 else f"{v:.3g}"
    return str(v)


#: units of the metric columns, for the colour bar and axis labels
UNITS = {
    "max_tracking_error": "rad",
    "rms_tracking_error": "rad",
    "max_velocity_error": "rad/s",
    "convergence_rate": "1/s",
    "diverged_at": "s",
    "wall_time_s": "s",
}


def _metric_label(metric: str) -> str:
    unit = "N·m" if metric.startswith("peak_torque[") else UNITS.get(metric)
    return f"{metric} ({unit})" if unit else metric


def _cmap():
    from matplotlib import colormaps

    return colormaps["viridis"].with_extremes(bad="0.75")
