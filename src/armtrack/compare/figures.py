"""The comparison's figures (drawn from the rows, nothing computed anew):

* ``errors_<robot>.png``: ‖q − q_d‖ against time, log scale, one panel per scenario, a line
  per scheme (tuned column);
* ``rms_map.png``: scheme × scenario map of the RMS error (log colour), one panel per robot
  and column, the best realisable scheme per scenario outlined, diverged cells marked ×,
  cells without a run left grey with their status.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle

from armtrack.compare.report import best_per_scenario

_STYLE = {"paper": ("k", "-", 2.0), "true_velocity": ("0.5", "--", 1.5)}


def error_figure(rows: Sequence[dict], robot: str, tuning: str = "tuned") -> Figure:
    rows = [r for r in rows if r["robot"] == robot and r["tuning"] == tuning]
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    schemes = list(dict.fromkeys(r["scheme"] for r in rows))
    ncol = min(4, len(scenarios))
    nrow = math.ceil(len(scenarios) / ncol)
    fig = Figure(figsize=(3.4 * ncol + 2.2, 2.6 * nrow), layout="constrained")
    axes = np.atleast_1d(fig.subplots(nrow, ncol, sharex=True, sharey=True, squeeze=False)).ravel()
    colours = dict(zip(schemes, [f"C{i}" for i in range(len(schemes))], strict=True))
    for ax, scen in zip(axes, scenarios, strict=False):
        for r in rows:
            if r["scenario"] != scen or not r.get("trace", {}).get("t"):
                continue
            c, ls, lw = _STYLE.get(r["scheme"], (colours[r["scheme"]], "-", 1.0))
            err = np.maximum(np.asarray(r["trace"]["error"]), 1e-12)
            z = 3 if r["scheme"] in _STYLE else 2  # the paper's scheme and the yardstick on top
            ax.semilogy(r["trace"]["t"], err, color=c, ls=ls, lw=lw, label=r["scheme"], zorder=z)
            if r["status"] == "diverged":
                ax.plot(r["trace"]["t"][-1], err[-1], "x", color=c, ms=7)
        ax.set_title(scen, fontsize=10)
        ax.grid(True, which="major", alpha=0.3)
        missing = {r["status"] for r in rows if r["scenario"] == scen and r["status"] in ("n/a", "refused")}
        if not ax.lines:
            ax.text(0.5, 0.5, "no run: " + ", ".join(sorted(missing)), transform=ax.transAxes, ha="center")
    for ax in axes[len(scenarios) :]:
        ax.set_visible(False)
    later = [e for r in rows for t, e in zip(r.get("trace", {}).get("t", []), r.get("trace", {}).get("error", []),
             strict=True) if t >= 0.1 and e > 0]  # fmt: skip
    if later:  # the runs may start on the reference (‖z1(0)‖ = 0): show from the smallest later error
        axes[0].set_ylim(bottom=0.5 * min(later))
    for ax in axes[::ncol]:
        ax.set_ylabel("‖q − q_d‖ (rad)")
    for ax in axes[-ncol:]:
        ax.set_xlabel("t (s)")
    handles, labels = [], []
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="outside right center", fontsize=8)
    fig.suptitle(f"{robot}: tracking error per scenario ({tuning.replace('_', ' ')}; × = diverged)")
    return fig


def rms_map(rows: Sequence[dict]) -> Figure:
    robots = list(dict.fromkeys(r["robot"] for r in rows))
    schemes = list(dict.fromkeys(r["scheme"] for r in rows))
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    tunings = ("same_bandwidth", "tuned")
    ok = [r["rms_error"] for r in rows if r["status"] == "ok" and r["rms_error"] > 0]
    norm = LogNorm(vmin=min(ok), vmax=max(ok)) if ok else None
    fig = Figure(figsize=(1.0 * len(scenarios) * len(tunings) + 4, 0.42 * len(schemes) * len(robots) + 2.0),
                 layout="constrained")  # fmt: skip
    axes = fig.subplots(len(robots), len(tunings), squeeze=False, sharex=True, sharey=True)
    image = None
    for i, robot in enumerate(robots):
        for j, tuning in enumerate(tunings):
            ax = axes[i, j]
            grid = np.full((len(schemes), len(scenarios)), np.nan)
            by = {(r["scheme"], r["scenario"]): r for r in rows if r["robot"] == robot and r["tuning"] == tuning}
            for a, name in enumerate(schemes):
                for b, scen in enumerate(scenarios):
                    r = by.get((name, scen))
                    if r is not None and r["status"] == "ok":
                        grid[a, b] = max(r["rms_error"], 1e-12)
            ax.set_facecolor("0.85")
            image = ax.imshow(grid, norm=norm, cmap="viridis", aspect="auto")
            for a, name in enumerate(schemes):
                for b, scen in enumerate(scenarios):
                    r = by.get((name, scen))
                    if r is None:
                        continue
                    if r["status"] == "diverged":
                        ax.text(b, a, "×", ha="center", va="center", color="red", fontsize=13, fontweight="bold")
                    elif r["status"] != "ok":
                        ax.text(b, a, r["status"], ha="center", va="center", fontsize=6, color="0.3")
            best = best_per_scenario(rows, robot, tuning)
            for b, scen in enumerate(scenarios):
                if scen in best:  # the best realisable scheme of the column, outlined
                    a = schemes.index(best[scen])
                    ax.add_patch(Rectangle((b - 0.5, a - 0.5), 1, 1, fill=False, ec="white", lw=2))
            ax.set_title(f"{robot}, {tuning.replace('_', ' ')}", fontsize=10)
            ax.set_xticks(range(len(scenarios)), scenarios, rotation=40, ha="right", fontsize=8)
            ax.set_yticks(range(len(schemes)), schemes, fontsize=8)
    if image is not None and norm is not None:
        fig.colorbar(image, ax=axes, label="RMS ‖q − q_d‖ (rad)", shrink=0.8)
    fig.suptitle("RMS tracking error (white box: best realisable scheme; × diverged; grey: no run)")
    return fig


def write_figures(rows: Sequence[dict], folder, fmt: str = "png") -> list[Path]:
    """``errors_<robot>.<fmt>`` per robot and ``rms_map.<fmt>`` (PNG, PDF or SVG, stamped as
    armtrack's), through the command's :class:`~armtrack.io.folder.OutputFolder`."""
    from armtrack.plotting import figure_name, write_figure

    figures = {figure_name(f"errors_{robot}", fmt): error_figure(rows, robot)
               for robot in dict.fromkeys(r["robot"] for r in rows)}  # fmt: skip
    figures[figure_name("rms_map", fmt)] = rms_map(rows)
    for name, fig in figures.items():
        with folder.file(name) as fh:
            write_figure(fig, fh, fmt)
    return [folder.path / name for name in figures]
