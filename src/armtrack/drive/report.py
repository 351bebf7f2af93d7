"""What a drive leaves in its output folder, and the model run beside it.

* ``trajectory.csv`` — the drive in the same format as ``armtrack run`` (every 0.01 s: ``t``,
  then per joint ``q, q_ref, v, v_hat, tau``; ``v`` is the robot's measured q̇, a diagnostic);
* ``drive.csv`` — every sample: ``t``, the robot-clock period (ms), the step latency of the
  tracker and of the whole callback (µs), the torque-limit flag, the published command
  u = τ − G(q) per joint (N·m), the measured joint positions ``q[joint]`` (rad) and the joint
  torque the robot reports ``tau_J[joint]`` (N·m): the log ``armtrack identify`` reads;
* ``robot.urdf`` — the robot's URDF with its flange load, as armtrack modelled it;
* ``experiment.toml`` — the same experiment on that URDF, for ``armtrack run``;
* ``model/`` — that ``armtrack run`` (``trajectory.csv``, ``summary.json``, figures);
* ``overlay.png`` — drive against model: per-joint tracking error and ‖q − q_d‖;
* ``summary.json`` — settings, checks, metrics of both runs, latencies, the abort reason.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from armtrack.errors import ConfigError
from armtrack.simulation.result import SimulationResult

#: the files a drive writes in its output folder (``model/`` holds armtrack run's own)
DRIVE_FILES = ("trajectory.csv", "drive.csv", "robot.urdf", "experiment.toml", "overlay.png", "summary.json")
CSV_DT = 0.01


def decimate(res: SimulationResult, dt: float = CSV_DT) -> SimulationResult:
    """The samples at (or, where the drive missed one, just after) the grid 0, dt, 2 dt, …"""
    from armtrack.simulation.result import SERIES

    if len(res.t) == 0:
        return res
    grid = np.arange(0.0, res.t[-1] + 1e-9, dt)
    idx = np.clip(np.searchsorted(res.t, grid - 1e-9), 0, len(res.t) - 1)  # at or just after each grid time
    idx = np.unique(idx)
    return SimulationResult(
        **{k: getattr(res, k)[idx] for k in SERIES},
        joint_names=res.joint_names,
        info=res.info,
        continuous_joints=res.continuous_joints,
        joint_kinds=res.joint_kinds,
    )


def check_drive_outputs(out: Path, *, overwrite: bool, fmt: str = "png") -> Path:
    """Refuse, before connecting, an output folder the drive could not write its log to.

    The checks of :func:`armtrack.io.outputs.check_output_folder` on ``out`` and the files of
    :data:`DRIVE_FILES` (none a symbolic link, dangling or not, even with ``overwrite``; none
    existing unless ``overwrite``), and on the model run's folder ``out/model`` as ``armtrack
    run`` checks its own. Nothing is created.

    Raises:
        ConfigError: the folder cannot be created or written, or is a file.
        OverwriteError: an output exists (without ``overwrite``) or is a symbolic link.
    """
    import armtrack.io.outputs as _outputs
    from armtrack.experiment import check_outputs

    out = _outputs.check_output_folder(out, files=DRIVE_FILES, folders=["model"], overwrite=overwrite,
                                       hint="choose another --out DIR")  # fmt: skip
    check_outputs(out / "model", overwrite=overwrite, fmt=fmt)
    return out


def open_drive_outputs(out: Path, *, overwrite: bool):
    """The drive's output folder opened and locked (before connecting) for the drive's life:
    an :class:`~armtrack.io.folder.OutputFolder` (see :func:`armtrack.io.outputs.output_folder`)."""
    import armtrack.io.outputs as _outputs

    return _outputs.output_folder(out, files=DRIVE_FILES, folders=["model"], overwrite=overwrite,
                                  hint="choose another --out DIR")  # fmt: skip


#: the columns of drive.csv before the command u per joint
_CSV_COLUMNS = ("t", "period_ms", "step_latency_us", "loop_latency_us", "at_torque_limit")
#: bytes kept for summary.json (it is a few kB)
SUMMARY_BYTES = 2**20
#: the longest number of drive.csv: sign, 10 significant digits, point, exponent ("-1.234567891e-300")
_NUMBER_BYTES = 17


def drive_csv_bytes(joint_names: Sequence[str], rows: int) -> int:
    """An upper bound of the size of ``drive.csv`` (bytes) for ``rows`` samples of these joints:
    the header, then per row 5 + 3 nv numbers of at most :data:`_NUMBER_BYTES` characters, their
    commas and the line end."""
    header = len(",".join([*_CSV_COLUMNS, *_joint_columns(joint_names)]).encode()) + 2
    return header + rows * ((len(_CSV_COLUMNS) + 3 * len(joint_names)) * (_NUMBER_BYTES + 1) + 2)


def reserve_log(folder, sizes: Mapping[str, int]) -> None:
    """Take the space of the drive's log (``drive.csv``, ``summary.json``) in the output folder
    before the robot moves (:meth:`OutputFolder.reserve <armtrack.io.folder.OutputFolder.reserve>`),
    so that a disk that fills during the drive cannot cost the log; written later with
    ``folder.write_bytes(name, data)``, into that space.

    Raises:
        ConfigError: the space cannot be taken (a full disk, a file size limit, a read-only
            folder); nothing is left behind when the folder is closed.
    """
    from armtrack.errors import OutputError

    try:
        for name, size in sizes.items():
            folder.reserve(name, size)
    except OutputError as exc:
        total = sum(sizes.values())
        raise ConfigError(
            f"refused before moving: cannot keep {total / 2**20:.1f} MiB in {folder.path} for the drive's log "
            f"({exc.reason}); free space there or choose another --out DIR"
        ) from None


def drive_csv_text(log) -> str:
    """``drive.csv``: one row per sample of the torque loop (see the module docstring)."""
    res: SimulationResult | None = log.result
    names = log.joint_names if res is None else res.joint_names
    header = [*_CSV_COLUMNS, *_joint_columns(names)]
    buffer = io.StringIO()
    w = csv.writer(buffer)
    w.writerow(header)
    t, q = (np.empty(0), np.empty((0, len(names)))) if res is None else (res.t, res.q)
    for k in range(len(t)):
        row = [t[k], log.period[k] * 1e3, log.step_latency[k] * 1e6, log.loop_latency[k] * 1e6,
               int(log.at_limit[k]), *log.command[k], *q[k], *log.joint_torque[k]]  # fmt: skip
        w.writerow([f"{x:.10g}" for x in row])
    return buffer.getvalue()


def _joint_columns(names: Sequence[str]) -> list[str]:
    """Per joint: the command u, the measured q (joint coordinates, rad) and the robot's tau_J."""
    return [*(f"u[{j}]" for j in names), *(f"q[{j}]" for j in names), *(f"tau_J[{j}]" for j in names)]


def _toml_value(x: Any) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, (int, float)):
        return repr(float(x)) if isinstance(x, float) else str(x)
    if isinstance(x, str):
        return json.dumps(x, ensure_ascii=False)
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in x) + "]"
    if isinstance(x, Mapping):  # an inline table, e.g. [robot] lock = {joint = 0.1}
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(v)}" for k, v in x.items()) + "}"
    raise TypeError(f"cannot write {x!r} to TOML")


def experiment_toml_text(data: Mapping[str, Any], header: str) -> str:
    """The experiment tables ``data`` (plain values and lists only) as TOML, ``header`` as comments."""
    lines = [f"# {line}" for line in header.splitlines()]
    for key, value in data.items():
        if not isinstance(value, Mapping):
            lines.append(f"{key} = {_toml_value(value)}")
    for key, value in data.items():
        if isinstance(value, Mapping):
            lines += ["", f"[{key}]"] + [f"{k} = {_toml_value(v)}" for k, v in value.items()]
    return "\n".join(lines) + "\n"


def write_experiment_toml(path: Path, data: Mapping[str, Any], header: str, *, overwrite: bool = False) -> None:
    """:func:`experiment_toml_text` written to ``path`` (atomically, never through a link)."""
    from armtrack.io.outputs import atomic_file

    with atomic_file(path, overwrite=overwrite, mode="w") as fh:
        fh.write(experiment_toml_text(data, header))


def overlay_figure(drive: SimulationResult, model: SimulationResult, *, title: str, aborted: str | None = None):
    """Tracking error of the drive (solid) against the model run (dashed), per joint (mrad),
    and ‖q − q_d‖ on a log scale; the model run is cut to the drive's length."""
    from matplotlib.figure import Figure

    model = model.window(0.0, float(drive.t[-1]) if len(drive.t) else 0.0)
    n = drive.n
    rows = (n + 2) // 2
    fig = Figure(figsize=(10.0, 2.1 * rows + 0.6), layout="constrained")
    axes = fig.subplots(rows, 2, sharex=True).ravel()
    zd, zm = drive.tracking_error * 1e3, model.tracking_error * 1e3
    for j in range(n):
        ax = axes[j]
        ax.plot(model.t, zm[:, j], "--", color="tab:blue", lw=1.2, label="model (armtrack run)")
        ax.plot(drive.t, zd[:, j], "-", color="tab:red", lw=1.0, label="robot (drive)")
        ax.axhline(0.0, color="0.6", lw=0.5)
        ax.set_ylabel(f"{drive.joint_names[j]}\nq − q_d [mrad]")
        ax.grid(alpha=0.3)
    ax = axes[n]
    ax.semilogy(model.t, np.linalg.norm(model.tracking_error, axis=1), "--", color="tab:blue", lw=1.2, label="model")
    ax.semilogy(drive.t, np.linalg.norm(drive.tracking_error, axis=1), "-", color="tab:red", lw=1.0, label="robot")
    ax.set_ylabel("‖q − q_d‖ [rad]")
    ax.grid(alpha=0.3, which="both")
    for ax in axes[n + 1 :]:
        ax.set_visible(False)
    for ax in axes[max(0, n - 1) : n + 1]:
        ax.set_xlabel("t [s]")
    axes[0].legend(loc="upper right", fontsize=8)
    fig.suptitle(title + (f"\n{aborted}" if aborted else ""), fontsize=10)
    return fig
