"""What a drive leaves in its output folder, and the model run beside it.

* ``trajectory.csv`` — the drive in the same format as ``armtrack run`` (every 0.01 s: ``t``,
  then per joint ``q, q_ref, v, v_hat, tau``; ``v`` is the robot's measured q̇, a diagnostic);
* ``drive.csv`` — every sample: ``t``, the robot-clock period (ms), the step latency of the
  tracker and of the whole callback (µs), the torque-limit flag and the published command
  u = τ − G(q) per joint (N·m);
* ``robot.urdf`` — the robot's URDF with its flange load, as armtrack modelled it;
* ``experiment.toml`` — the same experiment on that URDF, for ``armtrack run``;
* ``model/`` — that ``armtrack run`` (``trajectory.csv``, ``summary.json``, figures);
* ``overlay.png`` — drive against model: per-joint tracking error and ‖q − q_d‖;
* ``summary.json`` — settings, checks, metrics of both runs, latencies, the abort reason.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from armtrack.errors import OverwriteError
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


def check_drive_outputs(out: Path, *, overwrite: bool) -> None:
    """Refuse before connecting when a file the drive writes exists and ``overwrite`` is false."""
    from armtrack.experiment import check_outputs

    if out.exists() and not out.is_dir():
        raise OverwriteError(f"output folder {out} exists and is not a folder; choose another with --out DIR")
    existing = [out / f for f in DRIVE_FILES if (out / f).exists()]
    if existing and not overwrite:
        raise OverwriteError(
            f"{', '.join(map(str, existing))} already exist; pass --force to replace, or choose another --out DIR"
        )
    check_outputs(out / "model", overwrite=overwrite)


def write_drive_csv(path: Path, log, *, overwrite: bool = False) -> None:
    """``drive.csv``: one row per sample of the torque loop (see the module docstring)."""
    if path.exists() and not overwrite:
        raise OverwriteError(f"{path} exists; pass --force to replace it")
    res: SimulationResult = log.result
    n = len(res.t)
    step_lat = log.step_latency
    header = ["t", "period_ms", "step_latency_us", "loop_latency_us", "at_torque_limit"]
    header += [f"u[{j}]" for j in res.joint_names]
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for k in range(n):
            row = [res.t[k], log.period[k] * 1e3, step_lat[k] * 1e6, log.loop_latency[k] * 1e6, int(log.at_limit[k])]
            w.writerow([f"{x:.10g}" for x in row] + [f"{x:.10g}" for x in log.command[k]])


def _toml_value(x: Any) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, (int, float)):
        return repr(float(x)) if isinstance(x, float) else str(x)
    if isinstance(x, str):
        return json.dumps(x, ensure_ascii=False)
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in x) + "]"
    raise TypeError(f"cannot write {x!r} to TOML")


def write_experiment_toml(path: Path, data: Mapping[str, Any], header: str, *, overwrite: bool = False) -> None:
    """The experiment tables ``data`` (plain values and lists only) as a TOML file."""
    if path.exists() and not overwrite:
        raise OverwriteError(f"{path} exists; pass --force to replace it")
    lines = [f"# {line}" for line in header.splitlines()]
    for key, value in data.items():
        if not isinstance(value, Mapping):
            lines.append(f"{key} = {_toml_value(value)}")
    for key, value in data.items():
        if isinstance(value, Mapping):
            lines += ["", f"[{key}]"] + [f"{k} = {_toml_value(v)}" for k, v in value.items()]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")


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
