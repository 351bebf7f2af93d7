"""Figures from a :class:`~armtrack.simulation.SimulationResult`: draw only, compute nothing new.

Every helper takes the result, optionally an existing matplotlib ``Axes`` to draw into and the
joints to show (names or velocity indices; default all), and returns the
:class:`matplotlib.figure.Figure`. Figures are built as plain ``Figure`` objects, never through
pyplot's global state, so the helpers work headless (scripts, CI) and in notebooks (a returned
figure is displayed as a cell's value) without choosing a global backend. :func:`save_figure`
renders with the non-interactive Agg backend.

Units on the axes: time in s, positions in rad, velocities in rad/s, torques in N·m (for a
prismatic joint read m, m/s and N).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from armtrack.errors import ConfigError, OverwriteError, UnknownNameError
from armtrack.simulation.result import SimulationResult

JointSelection = Sequence[str | int] | None

#: size (in) of a single-axes figure and of the 2×2 overview
FIGSIZE = (7.0, 4.0)
OVERVIEW_FIGSIZE = (12.0, 8.0)
#: resolution of saved PNGs (dots per inch)
DPI = 150

T_LABEL = "t [s]"
#: the name :func:`save_figure` writes into a PNG's ``Software`` text chunk
SOFTWARE = "armtrack"
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def plot_tracking(
    result: SimulationResult, ax: Axes | None = None, joints: JointSelection = None, title: str | None = None
) -> Figure:
    """Joint trajectories: desired q_d(t) dotted, actual q(t) solid, one colour per joint (rad)."""
    ax = _axes(ax)
    for i, colour in _joints(result, joints):
        name = result.joint_names[i]
        ax.plot(result.t, result.q_ref[:, i], ":", color=colour, lw=2.0, label=f"{name} desired $q_d$")
        ax.plot(result.t, result.q[:, i], "-", color=colour, lw=1.2, label=f"{name} actual $q$")
    _finish(ax, "q [rad]", title or "Joint trajectories")
    return ax.figure


def plot_velocity_error(
    result: SimulationResult, ax: Axes | None = None, joints: JointSelection = None, title: str | None = None
) -> Figure:
    """Velocity estimation error q̇ − q̂̇ per joint (rad/s)."""
    ax = _axes(ax)
    err = result.velocity_error
    for i, colour in _joints(result, joints):
        ax.plot(result.t, err[:, i], "-", color=colour, lw=1.2, label=result.joint_names[i])
    ax.axhline(0.0, color="0.6", lw=0.6)
    _finish(ax, r"$\dot q - \dot{\hat q}$ [rad/s]", title or "Velocity estimation error")
    return ax.figure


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
    exponential decay ‖z1‖ ≈ a e^(−λt) is a straight line of slope −λ.
    """
    ax = _axes(ax)
    z1 = result.tracking_error
    selected = _joints(result, joints)
    if log:
        norm = np.linalg.norm(z1[:, [i for i, _ in selected]], axis=1)
        # exact zeros (e.g. z1(0) = 0) have no logarithm: leave them out of the line
        ax.semilogy(result.t, np.where(norm > 0.0, norm, np.nan), "-", color="C0", lw=1.2, label=r"$\|z_1\|$")
        _finish(ax, r"$\|z_1\|$ [rad]", title or "Tracking error norm")
    else:
        for i, colour in selected:
            ax.plot(result.t, z1[:, i], "-", color=colour, lw=1.2, label=result.joint_names[i])
        ax.axhline(0.0, color="0.6", lw=0.6)
        _finish(ax, r"$z_1 = q - q_d$ [rad]", title or "Tracking error")
    return ax.figure


def plot_torque(
    result: SimulationResult, ax: Axes | None = None, joints: JointSelection = None, title: str | None = None
) -> Figure:
    """Applied joint torque τ per joint (N·m); in sampled mode the held value, drawn as steps."""
    ax = _axes(ax)
    style = "steps-post" if result.info.get("mode") == "sampled" else "default"
    for i, colour in _joints(result, joints):
        ax.plot(result.t, result.tau[:, i], "-", color=colour, lw=1.2, drawstyle=style, label=result.joint_names[i])
    _finish(ax, r"$\tau$ [N·m]", title or "Joint torque")
    return ax.figure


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
    """Save ``fig`` as a PNG (150 dpi, Agg renderer) at ``path`` (which must end in ``.png``).

    The PNG's ``Software`` text chunk names armtrack (see :func:`saved_by_armtrack`).

    Raises:
        OverwriteError: ``path`` exists and ``overwrite`` is false.
        ConfigError: ``path`` does not end in ``.png``.
    """
    from armtrack import __version__

    path = Path(path)
    if path.suffix.lower() != ".png":
        raise ConfigError(f"save_figure writes PNG files; give a path ending in .png, got {str(path)!r}")
    if path.exists() and not overwrite:
        raise OverwriteError(f"{path} exists; pass overwrite=True to replace it")
    metadata = {"Software": f"{SOFTWARE} {__version__}"}
    fig.savefig(path, format="png", dpi=DPI, backend="agg", bbox_inches="tight", metadata=metadata)
    return path


def saved_by_armtrack(path: str | Path) -> bool:
    """Whether ``path`` is a PNG written by :func:`save_figure` (its ``Software`` text chunk).

    Reads the chunks before the image data only; a missing or unreadable file is ``False``.
    """
    try:
        with Path(path).open("rb") as fh:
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


def _finish(ax: Axes, ylabel: str, title: str) -> None:
    ax.set_xlabel(T_LABEL)
    ax.set_ylabel(ylabel)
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
    "plot_overview",
    "plot_torque",
    "plot_tracking",
    "plot_tracking_error",
    "plot_velocity_error",
    "save_figure",
    "saved_by_armtrack",
]
