"""Figures of a study's results table (draw only, compute nothing new).

* two axes on a grid: a heat map of one metric over (x, y), one cell per run; cells of runs
  that diverged are drawn grey and marked ×, runs with an error marked E;
* one axis: the metric against x (one line per combination of the other axes), diverged
  runs marked × on the bottom edge.

Values of an axis are placed at equal spacing with their values as tick labels, so a
logspace axis reads like a log axis; axes are labelled in words and units (:data:`AXIS_LABELS`).
Metrics that are positive are coloured on a log scale. With the sampling rate as one axis of
a heat map, the stability boundary predicted by the sampled-loop check can be drawn over it
(:mod:`armtrack.study.boundary`).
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


def heat_map(frame: Any, x: str, y: str, metric: str, *, title: str = "", ax=None, boundary=None):
    """A heat map of ``metric`` over axes ``x`` and ``y``; returns the Axes.

    ``boundary``: ``{value of the other axis: smallest stable rate (Hz)}`` when one axis is the
    sampling rate (:func:`armtrack.study.boundary.predicted_rates`), drawn as a line over the
    cells: the stability boundary the sampled-loop check predicts."""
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
    ax.set_xlabel(axis_label(x))
    ax.set_ylabel(axis_label(y))
    if boundary:
        _draw_boundary(ax, xs, ys, x, boundary)
    ax.set_title(title or f"{_metric_label(metric)}; grey ×: diverged, E: error", fontsize=10)
    return ax


def _draw_boundary(ax, xs: list, ys: list, x: str, boundary: dict) -> None:
    """The predicted boundary over the cells: at each level of the other axis, the position
    of its smallest stable rate on the rate axis (log-interpolated between the ticks)."""
    from armtrack.study.boundary import RATE_KEY, boundary_positions

    rate_on_x = x == RATE_KEY
    others, rates_axis = (ys, xs) if rate_on_x else (xs, ys)
    rates = [boundary.get(v, np.nan) for v in others]
    pos = boundary_positions(rates_axis, rates)
    along = np.arange(len(others), dtype=float)
    px, py = (pos, along) if rate_on_x else (along, pos)
    label = "predicted stability boundary (sampled-loop check, ρ = 1); stable at higher rates"
    ax.plot(px, py, color="white", lw=2.5, zorder=3)
    ax.plot(px, py, color="crimson", lw=1.4, ls="--", marker="o", ms=4, zorder=4, label=label)
    ax.set_xlim(-0.5, len(xs) - 0.5)
    ax.set_ylim(-0.5, len(ys) - 0.5)
    ax.figure.legend(loc="outside lower center", fontsize=8, frameon=False)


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
    ax.set_xlabel(axis_label(x))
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


#: a study axis (its dotted key) in words and units, for the figures' axes
AXIS_LABELS = {
    "simulation.rate": "sampling rate (Hz)",
    "simulation.t_final": "duration (s)",
    "simulation.substeps": "RK4 substeps per sample",
    "simulation.settle_time": "settle time (s)",
    "gains.K1": "K1 (N·m·s/rad)",
    "gains.Lambda1": "Λ1 (1/s)",
    "gains.L_d": "observer gain L_d (1/s)",
    "plant.damping": "plant damping (N·m·s/rad)",
    "plant.friction": "plant Coulomb friction (N·m)",
    "plant.armature": "plant rotor inertia (kg·m²)",
    "sensor.bits": "encoder resolution (bits)",
    "sensor.noise": "encoder noise (rad, standard deviation)",
    "sensor.delay": "measurement delay (samples)",
    "actuator.delay": "command delay (samples)",
    "trajectory.amplitude": "reference amplitude (rad)",
    "trajectory.frequency": "reference frequency (Hz)",
}


def axis_label(key: str) -> str:
    """``key`` in words and units (:data:`AXIS_LABELS`), the key in brackets on a second line;
    the key alone when armtrack has no words for it."""
    words = AXIS_LABELS.get(key)
    return f"{words}\n[{key}]" if words else key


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
