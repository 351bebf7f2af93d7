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

Units on the axes: time in s, positions in rad, velocities in rad/s, torques in N·m (for a
prismatic joint read m, m/s and N).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from armtrack.errors import ConfigError, UnknownNameError
from armtrack.io.outputs import atomic_file
from armtrack.simulation.result import SimulationResult

JointSelection = Sequence[str | int] | None

#: width (in) of a one-column and of a two-column figure, height (in) of one row of panels
WIDTH = 7.0
WIDE = 11.0
ROW_HEIGHT = 1.9
#: size (in) of a single-axes figure and of the 2×2 overview
FIGSIZE = (WIDTH, 4.0)
OVERVIEW_FIGSIZE = (12.0, 8.0)
#: resolution of saved raster figures (dots per inch)
DPI = 150
#: figure file formats :func:`save_figure` writes (``--format`` on the command line)
FORMATS = ("png", "pdf", "svg")

#: axis labels, all in mathtext with their units
T_LABEL = r"$t$ [s]"
Q_LABEL = r"$q$ [rad]"
Z1_LABEL = r"$z_1 = q - q_d$ [rad]"
Z1_NORM_LABEL = r"$\|z_1\| = \|q - q_d\|$ [rad]"
VERR_LABEL = r"$\dot q - \dot{\hat q}$ [rad/s]"
VERR_ABS_LABEL = r"$|\dot q_j - \dot{\hat q}_j|$ [rad/s]"
TAU_LABEL = r"$\tau$ [N·m]"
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
#: the name :func:`save_figure` writes into a figure's ``Software``/``Creator`` metadata
SOFTWARE = "armtrack"
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def plot_tracking(
    result: SimulationResult, ax: Axes | None = None, joints: JointSelection = None, title: str | None = None
) -> Figure:
    """Joint trajectories: desired q_d(t) dotted, actual q(t) solid (rad).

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
        _finish(ax, Q_LABEL, title)
        return ax.figure
    fig, axes = _panels(len(selected))
    for panel, (i, _) in zip(axes, selected, strict=True):
        panel.plot(result.t, result.q[:, i], "-", color="C0", lw=1.4, label=ACTUAL_LABEL)
        panel.plot(result.t, result.q_ref[:, i], ":", color="k", lw=1.8, label=DESIRED_LABEL)
        _panel(panel, result.joint_names[i], Q_LABEL)
    return _figure_done(fig, axes, title or "Joint trajectories")


def plot_velocity_error(
    result: SimulationResult, ax: Axes | None = None, joints: JointSelection = None, title: str | None = None
) -> Figure:
    """Velocity estimation error q̇ − q̂̇ per joint (rad/s).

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
        _finish(ax, VERR_LABEL, title)
        return ax.figure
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
    for panel, label in ((early, VERR_LABEL), (whole, VERR_ABS_LABEL)):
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
    """Tracking error z1 = q − q_d per joint (rad).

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
        ylabel, default = Z1_NORM_LABEL, "Tracking error norm"
    else:
        for k, (i, colour) in enumerate(selected):
            ax.plot(result.t, z1[:, i], color=colour, ls=_style(k), lw=1.2, label=result.joint_names[i])
        ax.axhline(0.0, color="0.6", lw=0.6)
        ylabel, default = Z1_LABEL, "Tracking error"
    _finish(ax, ylabel, None if own else title)
    if own:
        ax.figure.suptitle(title or default)
    return ax.figure


def plot_torque(
    result: SimulationResult, ax: Axes | None = None, joints: JointSelection = None, title: str | None = None
) -> Figure:
    """Applied joint torque τ per joint (N·m); in sampled mode the held value, drawn as steps.

    Without ``ax``: one panel per joint, each on its own scale (a wrist's torque is a small
    fraction of the shoulder's). With ``ax``: every selected joint in that axes.
    """
    style = "steps-post" if result.info.get("mode") == "sampled" else "default"
    selected = _joints(result, joints)
    if ax is not None:
        for k, (i, colour) in enumerate(selected):
            name = result.joint_names[i]
            ax.plot(result.t, result.tau[:, i], color=colour, ls=_style(k), lw=1.2, drawstyle=style, label=name)
        _finish(ax, TAU_LABEL, title)
        return ax.figure
    fig, axes = _panels(len(selected))
    for panel, (i, _) in zip(axes, selected, strict=True):
        panel.plot(result.t, result.tau[:, i], "-", color="C3", lw=1.2, drawstyle=style)
        _panel(panel, result.joint_names[i], TAU_LABEL)
    return _figure_done(fig, axes, title or "Joint torque", legend=False)


def plot_errors(result: SimulationResult, joints: JointSelection = None, title: str | None = None) -> Figure:
    """‖z1‖ (top) and |q̇_j − q̂̇_j| per joint (bottom) on logarithmic axes: rates and floors."""
    fig = Figure(figsize=(WIDTH, 6.5), layout="constrained")
    top, bottom = fig.subplots(2, 1, sharex=True)
    plot_tracking_error(result, ax=top, joints=joints, log=True)
    err = result.velocity_error
    for k, (i, colour) in enumerate(_joints(result, joints)):
        name = result.joint_names[i]
        bottom.semilogy(result.t, _positive(np.abs(err[:, i])), color=colour, ls=_style(k), lw=1.1, label=name)
    _finish(bottom, VERR_ABS_LABEL, None)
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


def save_figure(fig: Figure, path: str | Path, *, overwrite: bool = False) -> Path:
    """Save ``fig`` at ``path`` as PNG (150 dpi, Agg renderer), PDF or SVG, chosen by its suffix,
    atomically (a temporary file renamed once whole, see :func:`armtrack.io.outputs.atomic_file`).

    The file's metadata name armtrack (a PNG's ``Software`` text chunk, a PDF's or SVG's
    ``Creator``), see :func:`saved_by_armtrack`.

    Raises:
        OverwriteError: ``path`` exists and ``overwrite`` is false, or is a symbolic link.
        ConfigError: ``path`` does not end in ``.png``, ``.pdf`` or ``.svg``.
    """
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise ConfigError(
            f"save_figure writes {', '.join(FORMATS)} files; give a path ending in "
            f"{', '.join('.' + f for f in FORMATS)}, got {str(path)!r}"
        )
    with atomic_file(path, overwrite=overwrite) as fh:
        write_figure(fig, fh, fmt)
    return path


def write_figure(fig: Figure, fh, fmt: str) -> None:
    """Render ``fig`` into the binary file object ``fh`` as :func:`save_figure` does (``fmt``
    one of :data:`FORMATS`)."""
    from armtrack._version import __version__

    stamp = f"{SOFTWARE} {__version__}"
    metadata = {"Software": stamp} if fmt == "png" else {"Creator": stamp}
    backend = "agg" if fmt == "png" else None
    fig.savefig(fh, format=fmt, dpi=DPI, backend=backend, bbox_inches="tight", metadata=metadata)


def figure_name(stem: str, fmt: str = "png") -> str:
    """``stem.fmt`` after checking ``fmt`` is one of :data:`FORMATS`.

    Raises:
        ConfigError: an unknown format.
    """
    fmt = str(fmt).lower().lstrip(".")
    if fmt not in FORMATS:
        raise ConfigError(f"figure format must be one of {', '.join(FORMATS)}, got {fmt!r}")
    return f"{stem}.{fmt}"


def saved_by_armtrack(path: str | Path) -> bool:
    """Whether ``path`` is a figure written by :func:`save_figure` (its metadata name armtrack).

    For a PNG only the chunks before the image data are read; a missing or unreadable file is
    ``False``.
    """
    path = Path(path)
    try:
        if path.suffix.lower() == ".pdf":
            return f"/Creator ({SOFTWARE} ".encode() in path.read_bytes()
        if path.suffix.lower() == ".svg":
            head = path.read_bytes()[:4096]
            return b"<svg" in head and f"<dc:title>{SOFTWARE} ".encode() in head
        with path.open("rb") as fh:
            if fh.read(8) != _PNG_SIGNATURE:
                return False
            while True:
                head = fh.read(8)
                if len(head) < 8:
                    return False
                length, kind = int.from_bytes(head[:4], "big"), head[4:]
                if kind in (b"IDAT", b"IEND"):
                    return False
                data = fh.read(length + 4)[:length]  # the chunk and its CRC
                if kind == b"tEXt" and data.startswith(b"Software\x00" + SOFTWARE.encode()):
                    return True
    except OSError:
        return False


# ---------------------------------------------------------------------- helpers
def _axes(ax: Axes | None) -> Axes:
    if ax is not None:
        return ax
    return Figure(figsize=FIGSIZE, layout="constrained").add_subplot()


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
        lowest[ax.get_subplotspec().colspan.start] = ax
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
    "FORMATS",
    "figure_name",
    "plot_errors",
    "plot_overview",
    "plot_torque",
    "plot_tracking",
    "plot_tracking_error",
    "plot_velocity_error",
    "save_figure",
    "saved_by_armtrack",
]
