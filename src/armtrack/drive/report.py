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

import contextlib
import csv
import errno
import io
import json
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from armtrack.errors import ConfigError, OverwriteError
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
    )


def check_drive_outputs(out: Path, *, overwrite: bool, fmt: str = "png") -> Path:
    """Refuse, before connecting, an output folder the drive could not write its log to.

    ``out`` (created later, by :class:`LogReservation`) must be creatable and writable; no file
    the drive writes may be a symbolic link, dangling or not (never written through, even with
    ``overwrite``); none may exist unless ``overwrite``; the model run's folder ``out/model``
    is checked as ``armtrack run`` checks its own.

    Raises:
        ConfigError: the folder cannot be created or written, or is a file.
        OverwriteError: an output exists (without ``overwrite``) or is a symbolic link.
    """
    import armtrack.io.outputs as _outputs
    from armtrack.experiment import check_outputs

    out = _outputs.check_folder(out)
    files = [out / f for f in DRIVE_FILES]
    _outputs.check_no_links([*files, out / "model"])
    existing = [f for f in files if f.exists()]
    if existing and not overwrite:
        raise OverwriteError(
            f"{', '.join(map(str, existing))} already exist; pass --force to replace, or choose another --out DIR"
        )
    check_outputs(out / "model", overwrite=overwrite, fmt=fmt)
    return out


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


class LogReservation:
    """The space of the drive's log (``drive.csv``, ``summary.json``), taken in the output folder
    before the robot moves, so that a disk that fills during the drive cannot cost the log.

    Each file is a private temporary file in ``out`` (created exclusively, never through a
    link) whose blocks are allocated now (``posix_fallocate``, else written as zeros);
    :meth:`write` fills it from the start, cuts it to its length, syncs it and renames it to
    its name. :meth:`discard` removes what is left, and the folders this reservation created.

    Raises:
        ConfigError: the space cannot be taken (a full disk, a file size limit, a read-only
            folder); nothing is left behind.
    """

    def __init__(self, out: Path, sizes: Mapping[str, int]) -> None:
        self.out = out
        self._created: list[Path] = []
        self._files: dict[str, tuple[int, Path]] = {}
        try:
            missing = [p for p in (out, *out.parents) if not p.exists()]
            for folder in reversed(missing):
                folder.mkdir()
                self._created.append(folder)
            umask = os.umask(0o022)
            os.umask(umask)
            for name, size in sizes.items():
                fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=".armtrack-tmp", dir=out)
                self._files[name] = (fd, Path(tmp))
                os.fchmod(fd, 0o666 & ~umask)  # as an ordinary file, not mkstemp's 0600
                _allocate(fd, size)
        except OSError as exc:
            self.discard()
            total = sum(sizes.values())
            raise ConfigError(
                f"refused before moving: cannot keep {total / 2**20:.1f} MiB in {out} for the drive's log "
                f"({exc.strerror or exc}); free space there or choose another --out DIR"
            ) from None

    def write(self, name: str, data: bytes) -> Path:
        """Write ``data`` as ``out/name`` through its reserved file; returns the path written."""
        fd, tmp = self._files.pop(name)
        try:
            try:
                view = memoryview(data)
                while view:
                    view = view[os.pwrite(fd, view, len(data) - len(view)) :]
                os.ftruncate(fd, len(data))
                os.fsync(fd)
            finally:
                os.close(fd)
            final = self.out / name
            os.replace(tmp, final)
        except OSError:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise
        return final

    def discard(self) -> None:
        """Remove the reserved files not written and the folders created (when empty)."""
        for fd, tmp in self._files.values():
            with contextlib.suppress(OSError):
                os.close(fd)
            with contextlib.suppress(OSError):
                tmp.unlink()
        self._files.clear()
        for folder in reversed(self._created):
            with contextlib.suppress(OSError):
                folder.rmdir()
        self._created.clear()


def _allocate(fd: int, size: int) -> None:
    """Allocate ``size`` bytes of ``fd`` on disk (zeros where the file system has no fallocate)."""
    try:
        os.posix_fallocate(fd, 0, size)
        return
    except OSError as exc:
        if exc.errno not in (errno.EOPNOTSUPP, errno.EINVAL, errno.ENOSYS):
            raise
    block = bytes(1 << 16)
    for start in range(0, size, len(block)):
        os.pwrite(fd, block[: min(len(block), size - start)], start)
    os.fsync(fd)


def drive_csv_text(log) -> str:
    """``drive.csv``: one row per sample of the torque loop (see the module docstring)."""
    res: SimulationResult | None = log.result
    names = log.joint_names if res is None else res.joint_names
    header = [*_CSV_COLUMNS, *_joint_columns(names)]
    buffer = io.StringIO()
    w = csv.writer(buffer)
    w.writerow(header)
    for k in range(0 if res is None else len(res.t)):
        row = [res.t[k], log.period[k] * 1e3, log.step_latency[k] * 1e6, log.loop_latency[k] * 1e6,
               int(log.at_limit[k]), *log.command[k], *res.q[k], *log.joint_torque[k]]  # fmt: skip
        w.writerow([f"{x:.10g}" for x in row])
    return buffer.getvalue()


def _joint_columns(names: Sequence[str]) -> list[str]:
    """Per joint: the command u, the measured q (joint coordinates, rad) and the robot's tau_J."""
    return [*(f"u[{j}]" for j in names), *(f"q[{j}]" for j in names), *(f"tau_J[{j}]" for j in names)]


def write_drive_csv(path: Path, log, *, overwrite: bool = False) -> None:
    """``drive.csv`` written directly to ``path`` (not through a reservation)."""
    import armtrack.io.outputs as _outputs

    _outputs.replaceable(path, overwrite=overwrite)
    path.write_text(drive_csv_text(log), newline="")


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
