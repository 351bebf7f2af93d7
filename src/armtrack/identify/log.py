"""A recorded motion of the arm, read from a file and checked before anything is computed.

A log is the sampled joint positions and joint torques of one motion: t ``(T,)`` (s), q
``(T, nv)`` (joint coordinates, rad or m) and τ ``(T, nv)`` (N·m or N), with time strictly
increasing. Velocities are not needed (the identification differentiates q itself); a log may
carry v ``(T, nv)`` and a ``(T, nv)`` for ``derivatives="given"`` (exact values of a synthetic log).

Files read by :func:`read_log` (columns by name; others are ignored):

* armtrack's own ``trajectory.csv`` (``armtrack run``/``track``/``drive``): ``t``, ``q[joint]``,
  ``tau[joint]`` (the torque the controller applied), ``v[joint]``;
* the drive's ``drive.csv`` (every sample of the torque loop): ``t``, ``q[joint]`` and
  ``tau_J[joint]``, the joint torque the robot reports (used when there is no ``tau[joint]``);
* any CSV or Parquet file (``.parquet``) with ``t``, ``q[joint]``, ``tau[joint]`` and optionally
  ``v[joint]``, ``a[joint]``.

Refused, with the fix: a missing file or column (the joints the file has are listed), a cell
that is not a number, NaN or ±inf, time that does not increase, fewer than
:data:`MIN_SAMPLES` samples or less than :data:`MIN_DURATION` seconds. CSV files up to
:data:`MAX_LOG_BYTES` are read (a 10-minute log at 1 kHz of a 7-joint arm is about 300 MB).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import armtrack._validation as _checks
from armtrack.errors import ArmtrackFileNotFoundError, ConfigError, MissingDependencyError, NonFiniteError, ShapeError

#: the largest log file read (bytes)
MAX_LOG_BYTES = 4 * 2**30
#: the shortest log accepted: samples, and seconds
MIN_SAMPLES = 100
MIN_DURATION = 1.0
#: torque columns, in the order they are looked for
TORQUE_COLUMNS = ("tau", "tau_J")


@dataclass(frozen=True, eq=False)
class MotionLog:
    """One motion: t ``(T,)``, q and τ ``(T, nv)``, optionally v and a ``(T, nv)``; checked when built.

    Raises:
        ShapeError: arrays of the wrong shapes.
        NonFiniteError: NaN or inf (the message names the column and the time).
        ConfigError: time not strictly increasing, or a log too short to identify from.
    """

    t: np.ndarray
    q: np.ndarray
    tau: np.ndarray
    joint_names: tuple[str, ...]
    source: str = "python"
    v: np.ndarray | None = None
    a: np.ndarray | None = None

    def __post_init__(self) -> None:
        names = tuple(self.joint_names)
        object.__setattr__(self, "joint_names", names)
        t = np.array(self.t, dtype=float).reshape(-1)
        object.__setattr__(self, "t", t)
        for key in ("q", "tau", "v", "a"):
            value = getattr(self, key)
            if value is None:
                continue
            arr = np.array(value, dtype=float)
            if arr.shape != (t.size, len(names)):
                raise ShapeError(
                    f"{self.source}: {key} must have shape (T, nv) = ({t.size}, {len(names)}), got {arr.shape}"
                )
            object.__setattr__(self, key, arr)
        self._check_values()

    def _check_values(self) -> None:
        where, t = self.source, self.t
        bad = ~np.isfinite(t)
        if bad.any():
            k = int(np.argmax(bad))
            raise NonFiniteError(f"{where}: t is {t[k]} at row {k + 1}; every sample needs a finite time (s)")
        for key in ("q", "tau", "v", "a"):
            arr = getattr(self, key)
            if arr is not None and not np.all(np.isfinite(arr)):
                k, j = np.argwhere(~np.isfinite(arr))[0]
                raise NonFiniteError(
                    f"{where}: {key}[{self.joint_names[j]}] is {arr[k, j]} at row {k + 1} (t = {t[k]:.6g} s); "
                    "a log must be finite everywhere: cut the run before the gap, or repair the samples"
                )
        steps = np.diff(t)
        if steps.size and not np.all(steps > 0):
            k = int(np.argmax(~(steps > 0)))
            raise ConfigError(
                f"{where}: time does not increase at row {k + 2} (t = {t[k + 1]:.9g} s after {t[k]:.9g} s); a log "
                "holds one row per sample in time order: sort it, or give concatenated runs as separate logs"
            )
        if t.size < MIN_SAMPLES or t[-1] - t[0] < MIN_DURATION:
            raise ConfigError(
                f"{where}: too short to identify from: {t.size} samples over {t[-1] - t[0]:.3g} s (at least "
                f"{MIN_SAMPLES} samples and {MIN_DURATION:g} s); record a longer motion, e.g. an excitation of "
                "armtrack excite --duration 40"
            )

    @property
    def nv(self) -> int:
        return len(self.joint_names)

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    @property
    def rate(self) -> float:
        """1 / (median sample spacing) (Hz)."""
        return float(1.0 / np.median(np.diff(self.t)))


def read_log(path: str | Path, joint_names: Sequence[str], *, derivatives: bool = False) -> MotionLog:
    """The log in ``path`` (CSV or Parquet; see the module) for the joints ``joint_names``.

    ``derivatives`` also reads the ``v[joint]`` and ``a[joint]`` columns (they must be there).

    Raises:
        ArmtrackFileNotFoundError: no such file.
        ConfigError: not a regular file, too large, unreadable, a missing column or a cell that
            is not a number; and the checks of :class:`MotionLog`.
        MissingDependencyError: pandas (or pyarrow for Parquet) is not installed.
    """
    path = Path(path).expanduser()
    if not path.exists():
        raise ArmtrackFileNotFoundError(f"log not found: {path} (resolved to {path.resolve()}); check the path")
    _checks.regular_file(path, "log", MAX_LOG_BYTES)
    table = _read_table(path)
    columns = [str(c).strip() for c in table.columns]
    table.columns = columns
    t = _column(table, "t", path)
    q = np.column_stack([_column(table, f"q[{j}]", path, joint_names) for j in joint_names])
    torque = next((k for k in TORQUE_COLUMNS if f"{k}[{joint_names[0]}]" in columns), TORQUE_COLUMNS[0])
    tau = np.column_stack([_column(table, f"{torque}[{j}]", path, joint_names) for j in joint_names])
    v = a = None
    if derivatives:
        v = np.column_stack([_column(table, f"v[{j}]", path, joint_names) for j in joint_names])
        a = np.column_stack([_column(table, f"a[{j}]", path, joint_names) for j in joint_names])
    return MotionLog(t, q, tau, tuple(joint_names), source=str(path), v=v, a=a)


def _read_table(path: Path):
    try:
        import pandas as pd
    except ImportError as exc:
        raise MissingDependencyError(
            f"reading a log needs pandas ({exc}); install the identification extra: pip install 'armtrack[identify]'"
        ) from None
    try:
        if path.suffix.lower() == ".parquet":
            return pd.read_parquet(path)
        return pd.read_csv(path, skipinitialspace=True, encoding="utf-8-sig", low_memory=False)
    except ImportError as exc:
        raise MissingDependencyError(
            f"reading {path.name} needs pyarrow ({exc}); pip install 'armtrack[identify]'"
        ) from None
    except (ValueError, OSError, UnicodeDecodeError) as exc:  # pandas' parser errors are ValueErrors
        raise ConfigError(
            f"{path}: cannot read it as a table ({type(exc).__name__}: {_checks.short(str(exc), 120)}); a log is a "
            "CSV with a header row (t, q[joint], tau[joint], …) or a Parquet file"
        ) from None


def _column(table, name: str, path: Path, joints: Sequence[str] = ()) -> np.ndarray:
    if name not in table.columns:
        kind = name.split("[", 1)[0]
        have = [c for c in table.columns if c.startswith(kind + "[")] if "[" in name else list(table.columns)[:12]
        need = f"{kind}[{joints[0]}] … {kind}[{joints[-1]}] (one per moving joint)" if joints else f"'{name}'"
        raise ConfigError(
            f"{path}: no column '{name}'; a log needs {need}. Its {kind} columns are {have or 'none'}: record the "
            "joints the robot moves (check the robot's locked joints), or rename the columns"
        )
    col = table[name]
    values = np.asarray(col.to_numpy(), dtype=object) if col.dtype == object else col.to_numpy()
    if values.dtype == object:  # pandas read some cell as text: read every one strictly
        where = f"{path}: column '{name}'"
        values = np.array([_cell(cell, f"{where}, row {k + 1}") for k, cell in enumerate(values)])
    return np.asarray(values, dtype=float)


def _cell(cell: object, where: str) -> float:
    if isinstance(cell, (float, int)) and not isinstance(cell, bool):
        return float(cell)
    if isinstance(cell, str) and _checks.is_non_finite_word(cell):
        return float(cell.strip())  # NaN / inf: refused by MotionLog with the time of the sample
    return _checks.decimal(str(cell), where)


__all__ = ["MAX_LOG_BYTES", "MIN_DURATION", "MIN_SAMPLES", "MotionLog", "read_log"]
