"""Figures from a :class:`~armtrack.simulation.SimulationResult`: draw only, compute nothing new.

Every helper takes the result, optionally an existing matplotlib ``Axes`` to draw into and the
joints to show (names or velocity indices; default all), and returns the
:class:`matplotlib.figure.Figure`. Figures are built as plain ``Figure`` objects, never through
pyplot's global state, so the helpers work headless (scripts, CI) and in notebooks (a returned
figure is displayed as a cell's value) without choosing a global backend. :func:`save_figure`
renders with the non-interactive Agg backend.

Every label is mathtext with its unit. Without an ``ax``, the figures keep every line visible:
one panel per joint for trajectories and torques (joints that share a reference never hide
each other), the velocity error as its transient beside a logarithmic view of the whole run.

Units on the axes: time in s; positions, velocities and torques in each joint's own units
(:attr:`SimulationResult.units`: rad, rad/s, N·m for a revolute joint, m, m/s, N for a
prismatic one; an axis shared by both kinds names both, e.g. ``[rad, m]``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from armtrack.errors import ConfigError, UnknownNameError
from armtrack.io.figures import DPI, FORMATS, figure_name, save_figure, saved_by_armtrack, write_figure
from armtrack.simulation.result import SimulationResult

JointSelection = Sequence[str | int] | None

#: width (in) of a one-column and of a two-column figure, height (in) of one row of panels
WIDTH = 7.0
WIDE = 11.0
ROW_HEIGHT = 1.9
#: size (in) of a single-axes figure and of the 2×2 overview
FIGSIZE = (WIDTH, 4.0)
OVERVIEW_FIGSIZE = (12.0, 8.0)

#: the time axis; the joint axes are mathtext symbols with the unit of their quantity (axis_label)
T_LABEL = r"$t$ [s]"
SYMBOLS = {
    "q": (r"$q$", "position"),
    "z1": (r"$z_1 = q - q_d$", "position"),
    "z1_norm": (r"$\|z_1\| = \|q - q_d\|$", "position"),
    "verr": (r"$\dot q - \dot{\hat q}$", "velocity"),
    "verr_abs": (r"$|\dot q_j - \dot{\hat q}_j|$", "velocity"),
    "tau": (r"$\tau$", "effort"),
}
DESIRED_LABEL = r"desired $q_d$"
ACTUAL_LABEL = r"actual $q$"
#: line styles cycled with the colours, so lines that coincide stay distinguishable
LINESTYLES = ("-", "--", "-.", ":")
#: the transient window of the velocity-error figure ends where every joint's |q̇ − q̂̇| has
#: fallen for good below TRANSIENT_FRACTION of its peak, stretched by TRANSIENT_MARGIN and
#: at least MIN_TRANSIENT s long
TRANSIENT_FRACTION = 0.01
TRANSIENT_MARGIN = 1.5
MIN_TRANSIENT = 0.5


def plot_tracking(
    result: SimulationResult, ax: Axes | None = None, joints: JointSelection = None, title: str | None = None
) -> Figure:
    """Joint trajectories: desired q_d(t) dotted, actual q(t) solid (rad, or m).

    Without ``ax``: one panel per joint on a shared time axis (two columns beyond three
    joints), so joints that share a reference never hide each other, with one legend and one
    title for the figure. With ``ax``: every selected joint in that axes, a colour per joint.
    """
    selected = _joints(result, joints)
    if ax is not None:
        for i, colour in selected:
            name = result.joint_names[i]
            ax.plot(result.t, result.q_ref[:, i], ":", color=colour, lw=2.0, label=f"{name} {DESIRED_LABEL}")
            ax.plot(result.t, result.q[:, i], "-", color=colour, lw=1.2, label=f"{name} {ACTUAL_LABEL}")
        _finish(ax, axis_label("q", result, selected), title)
        return _figure_of(ax)
    fig, axes = _panels(len(selected))
    for panel, (i, _) in zip(axes, selected, strict=True):
        panel.plot(result.t, result.q[:, i], "-", color="C0", lw=1.4, label=ACTUAL_LABEL)
        panel.plot(result.t, result.q_ref[:, i], ":", color="k", lw=1.8, label=DESIRED_LABEL)
        _panel(panel, result.joint_names[i], axis_label("q", result, [(i, "")]))
    return _figure_done(fig, axes, title or "Joint trajectories")


def plot_velocity_error(
    result: SimulationResult, ax: Axes | None = None, joints: JointSelection = None, title: str | None = None
) -> Figure:
    """Velocity estimation error q̇ − q̂̇ per joint (rad/s, or m/s).

    Without ``ax``: two panels, the signed error over the transient (from t = 0 until every
    joint's error has stayed below 1 % of its peak, times 1.5, at least 0.5 s) and
    |q̇_j − q̂̇_j| over the whole run on a logarithmic axis, on which exponential convergence
    is a straight line. With ``ax``: the signed error over the whole run in that axes.
    """
    err = result.velocity_error
    selected = _joints(result, joints)
    if ax is not None:
        for k, (i, colour) in enumerate(selected):
            ax.plot(result.t, err[:, i], color=colour, ls=_style(k), lw=1.2, label=result.joint_names[i])
        ax.axhline(0.0, color="0.6", lw=0.6)
        _finish(ax, axis_label("verr", result, selected), title)
        return _figure_of(ax)
    fig = Figure(figsize=(WIDE, 4.2), layout="constrained")
    early, whole = fig.subplots(1, 2)
    t_end = _transient_end(result.t, err[:, [i for i, _ in selected]])
    first = result.t <= t_end
    for k, (i, colour) in enumerate(selected):
        name = result.joint_names[i]
        early.plot(result.t[first], err[first, i], color=colour, ls=_style(k), lw=1.3, label=name)
        whole.semilogy(result.t, _positive(np.abs(err[:, i])), color=colour, ls=_style(k), lw=1.1, label=name)
    early.axhline(0.0, color="0.6", lw=0.6)
    early.set_title(rf"transient, $0 \leq t \leq {t_end:.2g}$ s", fontsize="medium")
    whole.set_title("whole run, logarithmic scale", fontsize="medium")
    for panel, label in (
        (early, axis_label("verr", result, selected)),
        (whole, axis_label("verr_abs", result, selected)),
    ):
        panel.set_xlabel(T_LABEL)
        panel.set_ylabel(label)
        panel.grid(True, alpha=0.3)
    _figure_legend(fig, early)
    fig.suptitle(title or "Velocity estimation error")
    return fig


def plot_tracking_error(
    result: SimulationResult,
    ax: Axes | None = None,
    joints: JointSelection = None,
    title: str | None = None,
    *,
    log: bool = False,
) -> Figure:
    """Tracking error z1 = q − q_d per joint (rad, or m).

    With ``log=True``: the norm ‖z1‖ of the selected joints on a logarithmic axis, on which an
    exponential decay ‖z1‖ ≈ a e^(−λt) is a straight line of slope −λ (the rate that
    :meth:`SimulationResult.metrics` fits).
    """
    own = ax is None
    ax = _axes(ax)
    z1 = result.tracking_error
    selected = _joints(result, joints)
    if log:
        norm = np.linalg.norm(z1[:, [i for i, _ in selected]], axis=1)
        # exact zeros (e.g. z1(0) = 0) have no logarithm: leave them out of the line
        ax.semilogy(result.t, _positive(norm), "-", color="C0", lw=1.2, label=r"$\|z_1\|$")
        ylabel, default = axis_label("z1_norm", result, selected), "Tracking error norm"
    else:
        for k, (i, colour) in enumerate(selected):
            ax.plot(result.t, z1[:, i], color=colour, ls=_style(k), lw=1.2, label=result.joint_names[i])
        ax.axhline(0.0, color="0.6", lw=0.6)
        ylabel, default = axis_label("z1", result, selected), "Tracking error"
    _finish(ax, ylabel, None if own else title)
    if own:
        ax.figure.suptitle(title or default)
    return _figure_of(ax)


def plot_torque(
    result: SimulationResult, ax: Axes | None = None, joints: JointSelection = None, title: str | None = None
) -> Figure:
    """Applied joint torque τ per joint (N·m, or N); in sampled mode the held value, drawn as steps.

    Without ``ax``: one panel per joint, each on its own scale (a wrist's torque is a small
    fraction of the shoulder's). With ``ax``: every selected joint in that axes.
    """
    style = "steps-post" if result.info.get("mode") == "sampled" else "default"
    selected = _joints(result, joints)
    if ax is not None:
        for k, (i, colour) in enumerate(selected):
            name = result.joint_names[i]
            ax.plot(result.t, result.tau[:, i], color=colour, ls=_style(k), lw=1.2, drawstyle=style, label=name)
        _finish(ax, axis_label("tau", result, selected), title)
        return _figure_of(ax)
    fig, axes = _panels(len(selected))
    for panel, (i, _) in zip(axes, selected, strict=True):
        panel.plot(result.t, result.tau[:, i], "-", color="C3", lw=1.2, drawstyle=style)
        _panel(panel, result.joint_names[i], axis_label("tau", result, [(i, "")]))
    return _figure_done(fig, axes, title or "Joint torque", legend=False)


def plot_errors(result: SimulationResult, joints: JointSelection = None, title: str | None = None) -> Figure:
    """‖z1‖ (top) and |q̇_j − q̂̇_j| per joint (bottom) on logarithmic axes: rates and floors."""
    fig = Figure(figsize=(WIDTH, 6.5), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    plot_tracking_error(result, ax=top, joints=joints, log=True)
    err, selected = result.velocity_error, _joints(result, joints)
    for k, (i, colour) in enumerate(selected):
        name = result.joint_names[i]
        bottom.semilogy(result.t, _positive(np.abs(err[:, i])), color=colour, ls=_style(k), lw=1.1, label=name)
    _finish(bottom, axis_label("verr_abs", result, selected), None)
    top.set_xlabel("")
    fig.suptitle(title or "Tracking and velocity estimation errors")
    return fig


def plot_overview(result: SimulationResult, joints: JointSelection = None, title: str | None = None) -> Figure:
    """A 2×2 grid: trajectories, velocity estimation error, tracking error (log norm), torque."""
    fig = Figure(figsize=OVERVIEW_FIGSIZE, layout="constrained")
    axes = fig.subplots(2, 2, sharex=True)
    plot_tracking(result, ax=axes[0, 0], joints=joints)
    plot_velocity_error(result, ax=axes[0, 1], joints=joints)
    plot_tracking_error(result, ax=axes[1, 0], joints=joints, log=True)
    plot_torque(result, ax=axes[1, 1], joints=joints)
    for ax in axes[0]:  # the time axis is shared: label it once, on the bottom row
        ax.set_xlabel("")
    if title:
        fig.suptitle(title)
    return fig


# ---------------------------------------------------------------------- helpers
def axis_label(name: str, result: SimulationResult, selected: Sequence[tuple[int, str]] | None = None) -> str:
    """The label of a joint axis of :data:`SYMBOLS` with the unit of the ``selected`` joints
    (``(index, colour)`` pairs of :func:`_joints`; default all): ``"$q$ [rad]"``, ``"$q$ [m]"``."""
    symbol, quantity = SYMBOLS[name]
    chosen = None if selected is None else [i for i, _ in selected]
    return f"{symbol} [{result.units.common(quantity, chosen)}]"


def _axes(ax: Axes | None) -> Axes:
    if ax is not None:
        return ax
    return Figure(figsize=FIGSIZE, layout="constrained").add_subplot()


def _figure_of(ax: Axes) -> Figure:
    """The figure that holds ``ax`` (the top-level one when ``ax`` is in a subfigure)."""
    fig = ax.figure
    return fig if isinstance(fig, Figure) else fig.figure


def _panels(n: int) -> tuple[Figure, list[Axes]]:
    """A figure of ``n`` panels sharing the time axis: one column up to three, else two."""
    cols = 1 if n <= 3 else 2
    rows = -(-n // cols)
    fig = Figure(figsize=(WIDTH if cols == 1 else WIDE, 0.9 + ROW_HEIGHT * rows), layout="constrained")
    grid = list(fig.subplots(rows, cols, sharex=True, squeeze=False).ravel())
    for extra in grid[n:]:  # an odd count in two columns: the last cell stays empty
        extra.remove()
    return fig, grid[:n]


def _panel(ax: Axes, joint: str, ylabel: str) -> None:
    """Name the panel's joint in its y label (above the quantity), where it hides no line."""
    ax.set_ylabel(f"{joint}\n{ylabel}")
    ax.grid(True, alpha=0.3)


def _figure_done(fig: Figure, axes: list[Axes], title: str, *, legend: bool = True) -> Figure:
    """Label the time axis under the lowest panel of each column; one legend, one title."""
    lowest: dict[int, Axes] = {}
    for ax in axes:
        spec = ax.get_subplotspec()
        lowest[0 if spec is None else spec.colspan.start] = ax
    for ax in lowest.values():
        ax.set_xlabel(T_LABEL)
        ax.tick_params(labelbottom=True)
    if legend:
        _figure_legend(fig, axes[0])
    fig.suptitle(title)
    return fig


def _figure_legend(fig: Figure, source: Axes) -> None:
    handles, labels = source.get_legend_handles_labels()
    if handles:
        ncol = min(len(labels), 7)
        fig.legend(handles, labels, loc="outside lower center", ncol=ncol, fontsize="small", frameon=False)


def _style(k: int) -> str:
    """The line style of the k-th line of an axes: colours repeat every 10, styles every 4."""
    return LINESTYLES[k % len(LINESTYLES)]


def _positive(x: np.ndarray) -> np.ndarray:
    """``x`` with its non-positive entries replaced by NaN (a log axis cannot show them)."""
    return np.where(x > 0.0, x, np.nan)


def _transient_end(t: np.ndarray, err: np.ndarray) -> float:
    """End (s) of the transient: after it every column of ``err`` stays below
    TRANSIENT_FRACTION of its peak; stretched by TRANSIENT_MARGIN, at least MIN_TRANSIENT."""
    peak = np.abs(err).max(axis=0)
    above = np.abs(err) > TRANSIENT_FRACTION * np.where(peak > 0, peak, np.inf)
    rows = np.flatnonzero(above.any(axis=1))
    last = t[rows[-1]] - t[0] if rows.size else 0.0
    return float(min(t[-1], t[0] + max(MIN_TRANSIENT, TRANSIENT_MARGIN * last)))


def _joints(result: SimulationResult, joints: JointSelection) -> list[tuple[int, str]]:
    """(velocity index, colour) of each selected joint; colours follow the joint's index."""
    names = list(result.joint_names)
    if joints is None:
        return [(i, f"C{i % 10}") for i in range(len(names))]
    if isinstance(joints, (str, int)):
        joints = [joints]
    if len(joints) == 0:
        raise ConfigError(f"joints= selects no joint; give names or indices of {names}, or None for all")
    out = []
    for j in joints:
        if isinstance(j, (int, np.integer)) and not isinstance(j, bool):
            if not 0 <= j < len(names):
                raise UnknownNameError(f"joint index {j} is out of range; the result has {len(names)} joints {names}")
            i = int(j)
        elif j in names:
            i = names.index(j)
        else:
            raise UnknownNameError(f"unknown joint {j!r}; the result's joints are {names}")
        out.append((i, f"C{i % 10}"))
    return out


def _finish(ax: Axes, ylabel: str, title: str | None) -> None:
    ax.set_xlabel(T_LABEL)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.grid(True, alpha=0.3)
    n_entries = len(ax.get_legend_handles_labels()[1])
    if n_entries <= 6:
        ax.legend(loc="best", fontsize="small")
    else:  # many joints: a legend beside the axes instead of over the curves
        ax.legend(
            loc="upper left",
            bbox_to_anchor=(1.01, 1.0),
            fontsize="x-small",
            ncol=1 + n_entries // 15,
            borderaxespad=0.0,
        )


__all__ = [
    "DPI",
    "FORMATS",
    "axis_label",
    "figure_name",
    "plot_errors",
    "plot_overview",
    "plot_torque",
    "plot_tracking",
    "plot_tracking_error",
    "plot_velocity_error",
    "save_figure",
    "saved_by_armtrack",
    "write_figure",
]
