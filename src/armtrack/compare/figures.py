"""The comparison's figures (drawn from the rows, nothing computed anew):

* ``errors_<robot>.png``: ‖q − q_d‖ against time, log scale, a row of panels per scenario,
  the same-bandwidth column left and the tuned one right, a line per scheme (colour and dash
  pattern both differ), each trace from its first nonzero sample (no log 0);
* ``rms_map.png``: scheme × scenario map of the RMS error (log colour, the value written in
  each cell as in ``comparison.md``), one panel per robot and column, the best realisable
  scheme per scenario outlined, diverged cells marked × with the time, cells without a run
  left grey with their status.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure
from matplotlib.layout_engine import PlaceHolderLayoutEngine
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle

from armtrack.compare.report import best_per_scenario, cell

#: the paper's scheme and the yardstick: drawn on top, black and grey
_STYLE = {"paper": ("k", "-", 2.0), "true_velocity": ("0.45", "--", 1.5)}
#: the other schemes cycle through these colours and line styles together (ten readable schemes)
_COLOURS = ("C0", "C1", "C2", "C3", "C4", "C5", "C6", "C8", "C9", "C7")
_DASHES = ("-", "--", "-.", ":", (0, (5, 1, 1, 1, 1, 1)))
#: the two columns of the figure, as the rows call them
TUNINGS = ("same_bandwidth", "tuned")


def scheme_styles(schemes: Sequence[str]) -> dict[str, tuple[str, object, float]]:
    """(colour, line style, width) per scheme: colour and dash pattern both change from one
    scheme to the next, so no two of up to ten schemes look alike in colour or in grey."""
    styles: dict[str, tuple[str, object, float]] = {}
    k = 0
    for name in schemes:
        if name in _STYLE:
            styles[name] = _STYLE[name]
            continue
        styles[name] = (_COLOURS[k % len(_COLOURS)], _DASHES[k % len(_DASHES)], 1.2)
        k += 1
    return styles


def positive_trace(t: Sequence[float], error: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """The samples of an error trace a log axis can show: from the first nonzero sample on,
    finite and positive ones only (a run started on the reference has ‖z1(0)‖ = 0: log 0 = −∞)."""
    times, e = np.asarray(t, dtype=float), np.asarray(error, dtype=float)
    keep = np.isfinite(e) & (e > 0)
    return times[keep], e[keep]


def error_figure(rows: Sequence[dict], robot: str) -> Figure:
    """‖q − q_d‖ (rad) against t (s) on a log axis: a row of panels per scenario, the
    same-bandwidth column on the left and the tuned one on the right, a line per scheme."""
    rows = [r for r in rows if r["robot"] == robot]
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    schemes = list(dict.fromkeys(r["scheme"] for r in rows))
    styles = scheme_styles(schemes)
    fig = Figure(figsize=(11.0, 1.9 * len(scenarios) + 1.6))
    legend_rows = -(-len(styles) // 5)
    _fixed_margins(fig, len(scenarios), len(TUNINGS), left=0.8, right=0.15, top=0.75, bottom=0.6 + 0.2 * legend_rows)
    axes = fig.subplots(len(scenarios), len(TUNINGS), sharex=True, sharey=True, squeeze=False)
    for i, scen in enumerate(scenarios):
        for j, tuning in enumerate(TUNINGS):
            _error_panel(axes[i, j], [r for r in rows if r["scenario"] == scen and r["tuning"] == tuning], styles)
            axes[i, j].set_title(f"{scen}, {tuning.replace('_', ' ')}", fontsize=9)
        axes[i, 0].set_ylabel("‖q − q_d‖ (rad)", fontsize=8)
    for ax in axes[-1]:
        ax.set_xlabel("t (s)")
    handles = [Line2D([], [], color=c, ls=ls, lw=lw) for c, ls, lw in styles.values()]
    fig.legend(handles, list(styles), loc="lower center", bbox_to_anchor=(0.5, 0.04 / fig.get_figheight()),
               ncol=min(5, len(styles)), fontsize=8)  # fmt: skip
    fig.suptitle(
        f"{robot}: tracking error per scenario; left every velocity source at the same bandwidth, right tuned\n"
        "(log axis from each run's first nonzero sample; × = diverged, the line ends there)",
        fontsize=10, y=1.0 - 0.1 / fig.get_figheight(), va="top",
    )  # fmt: skip
    return fig


def _fixed_margins(fig: Figure, rows: int, cols: int, *, left: float, right: float, top: float, bottom: float) -> None:
    """Margins and gaps fixed in inches (the labels these figures carry are known), instead of
    constrained layout, which measures every tick label of every panel once more before the
    figure is drawn (half of the figure's drawing time): 0.45 in between rows for a panel's
    title, 0.3 in between columns."""
    w, h = fig.get_figwidth(), fig.get_figheight()
    gap_h, gap_w = 0.45, 0.3
    axes_h = (h - top - bottom - (rows - 1) * gap_h) / rows
    axes_w = (w - left - right - (cols - 1) * gap_w) / cols
    fig.subplots_adjust(left=left / w, right=1 - right / w, top=1 - top / h, bottom=bottom / h,
                        hspace=gap_h / axes_h, wspace=gap_w / axes_w)  # fmt: skip
    # the layout is final: saved as it is, without a tight bounding box (a second draw)
    fig.set_layout_engine(PlaceHolderLayoutEngine(adjust_compatible=True, colorbar_gridspec=True))


def _error_panel(ax, rows: Sequence[dict], styles: dict) -> None:
    for r in rows:
        t, err = positive_trace(r.get("trace", {}).get("t", []), r.get("trace", {}).get("error", []))
        if not t.size:
            continue
        c, ls, lw = styles[r["scheme"]]
        z = 3 if r["scheme"] in _STYLE else 2  # the paper's scheme and the yardstick on top
        ax.semilogy(t, err, color=c, ls=ls, lw=lw, label=r["scheme"], zorder=z)
        if r["status"] == "diverged":
            ax.plot(t[-1], err[-1], "x", color=c, ms=8, mew=2, zorder=4)
    ax.grid(True, which="major", alpha=0.3)
    if not ax.lines:
        missing = sorted({r["status"] for r in rows if r["status"] in ("n/a", "refused")})
        ax.text(0.5, 0.5, "no run: " + (", ".join(missing) or "none"), transform=ax.transAxes, ha="center")


def rms_map(rows: Sequence[dict]) -> Figure:
    robots = list(dict.fromkeys(r["robot"] for r in rows))
    schemes = list(dict.fromkeys(r["scheme"] for r in rows))
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    tunings = ("same_bandwidth", "tuned")
    ok = [r["rms_error"] for r in rows if r["status"] == "ok" and r["rms_error"] > 0]
    norm = LogNorm(vmin=min(ok), vmax=max(ok)) if ok else None
    fig = Figure(figsize=(1.15 * len(scenarios) * len(tunings) + 4, 0.42 * len(schemes) * len(robots) + 2.0),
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
            _cell_texts(ax, by, schemes, scenarios, norm)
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
    fig.suptitle("RMS tracking error ‖q − q_d‖ (rad), as in comparison.md (white box: best realisable scheme; "
                 "× diverged at t; grey: no run)")  # fmt: skip
    return fig


def _cell_texts(ax, by: dict, schemes: Sequence[str], scenarios: Sequence[str], norm) -> None:
    """Each cell's entry of the comparison table (:func:`~armtrack.compare.report.cell`: the RMS
    error in rad to three digits, ``div. t s`` or the status), so that ties within 10 % can be
    read; white on the dark end of the colour map, black on the light end."""
    for a, name in enumerate(schemes):
        for b, scen in enumerate(scenarios):
            r = by.get((name, scen))
            if r is None:
                continue
            text, colour = cell(r), "0.2"
            if r["status"] == "ok" and norm is not None:
                colour = "white" if norm(max(r["rms_error"], 1e-12)) < 0.55 else "black"
            elif r["status"] == "diverged":
                text, colour = "× " + text, "red"
            ax.text(b, a, text, ha="center", va="center", fontsize=6.5, color=colour,
                    fontweight="bold" if r["status"] == "diverged" else "normal")  # fmt: skip


def write_figures(rows: Sequence[dict], folder, fmt: str = "png") -> list[Path]:
    """``errors_<robot>.<fmt>`` per robot and ``rms_map.<fmt>`` (PNG, PDF or SVG, stamped as
    armtrack's), through the command's :class:`~armtrack.io.folder.OutputFolder`. On Linux the
    figures are drawn side by side in forked processes (they share nothing; each returns its
    file's bytes, which this process writes): the three take the time of the longest."""
    from armtrack.plotting import figure_name

    robots = list(dict.fromkeys(r["robot"] for r in rows))
    jobs = [(figure_name(f"errors_{robot}", fmt), robot) for robot in robots]
    jobs.append((figure_name("rms_map", fmt), None))
    blobs = _drawn(rows, jobs, fmt)
    for (name, _), data in zip(jobs, blobs, strict=True):
        with folder.file(name) as fh:
            fh.write(data)
    return [folder.path / name for name, _ in jobs]


#: the rows the forked drawing processes read (set before the fork, cleared after)
_ROWS: list[dict] = []


def _drawn(rows: Sequence[dict], jobs: list[tuple[str, str | None]], fmt: str) -> list[bytes]:
    """The bytes of each job's figure (robot: its error figure; None: the RMS map)."""
    import multiprocessing
    import os
    import sys

    if sys.platform != "linux" or len(jobs) < 2 or (os.cpu_count() or 1) < 2:
        return [_draw(rows, robot, fmt) for _, robot in jobs]
    _ROWS[:] = rows
    try:
        with multiprocessing.get_context("fork").Pool(len(jobs)) as pool:
            return pool.starmap(_draw_forked, [(robot, fmt) for _, robot in jobs])
    finally:
        _ROWS.clear()


def _draw_forked(robot: str | None, fmt: str) -> bytes:
    return _draw(_ROWS, robot, fmt)


def _draw(rows: Sequence[dict], robot: str | None, fmt: str) -> bytes:
    import io

    from armtrack.plotting import write_figure

    fig = rms_map(rows) if robot is None else error_figure(rows, robot)
    buffer = io.BytesIO()
    write_figure(fig, buffer, fmt)
    return buffer.getvalue()
