"""``SimulationResult``: the time series of one closed-loop run, and its metrics."""

from __future__ import annotations

import csv
import json
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import armtrack._validation as _validation
from armtrack.errors import ConfigError
from armtrack.io.formats import stride
from armtrack.io.outputs import atomic_file
from armtrack.models.units import JointUnits

#: the per-joint CSV columns, in order; each becomes ``name[joint]``
CSV_FIELDS = ("q", "q_ref", "v", "v_hat", "tau")
#: the time series a result holds, in order
SERIES = ("t", "q", "v", "q_hat", "v_hat", "q_ref", "v_ref", "a_ref", "tau")
#: the rate fit stops where ‖z1‖ comes within this factor of the level the run ends at
PLATEAU_FACTOR = 3.0


@dataclass(frozen=True)
class Metrics:
    """Figures of merit of a run, computed over ``t ≥ settle_time``.

    Attributes:
        settle_time: start of the evaluation window (s).
        max_tracking_error: max over the window of ‖z1(t)‖₂ = ‖q − q_d‖ (rad).
        rms_tracking_error: RMS over the window of ‖z1(t)‖₂ (rad).
        max_velocity_error: max over the window of ‖q̇ − q̂̇‖₂ (rad/s).
        convergence_rate: λ (1/s) of the least-squares fit log‖z1‖ ≈ a − λ t over the decay:
            from the peak of ‖z1‖ until it first falls below the larger of ``fit_floor`` and
            ``PLATEAU_FACTOR`` × the error level the run ends at (the max of ‖z1‖ over its last
            10 %), or the end. The second bound keeps a residual floor (sampling, quantisation,
            model mismatch) out of the fit. NaN when fewer than ten samples are in that window
            (no decay to fit).
        fit_window: the (start, end) times (s) used for the fit.
        peak_torque: max ``|τ_j|`` over the whole run, per joint (N·m).

    A run that ends before ``settle_time`` (e.g. the partial result of a divergence) is
    evaluated over its last sample.
    """

    settle_time: float
    max_tracking_error: float
    rms_tracking_error: float
    max_velocity_error: float
    convergence_rate: float
    fit_window: tuple[float, float]
    peak_torque: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["fit_window"] = list(self.fit_window)
        return d


@dataclass(frozen=True)
class SimulationResult:
    """Time series of a closed-loop run; time along the first axis.

    Positions are joint coordinates (one per degree of freedom, rad or m; for a continuous
    joint the unwrapped angle), so every array except ``t`` has shape ``(T, nv)``.

    Attributes:
        t: sample times (s), ``(T,)``.
        q, v: true joint positions (rad) and velocities (rad/s).
        q_hat, v_hat: the observer's position and velocity estimates.
        q_ref, v_ref, a_ref: the reference q_d, q̇_d, q̈_d.
        tau: applied torque (N·m); in sampled mode the value held from that sample on.
        joint_names: names of the nv joints.
        info: JSON-ready description of the run (robot, mode, rate, gains, solver).
        extra: further per-joint series ``(T, nv)`` by name, e.g. ``"tau_d_hat"``, a
            disturbance observer's estimate (N·m); the CSV writes them after the others as
            ``name[joint]``. Empty for most runs.
        continuous_joints: per joint, whether it is continuous (its angle is unwrapped).
        joint_kinds: per joint, ``"revolute"``, ``"continuous"`` or ``"prismatic"``; it gives
            the units (:attr:`units`: rad, rad/s, N·m, or m, m/s, N for a prismatic joint).
            Default: continuous or revolute, from ``continuous_joints``.

    Every series is stored read-only: a float64 array that is already read-only is kept as
    given (no copy; the simulators hand over their own buffers this way), anything else is
    copied first.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    q_hat: np.ndarray
    v_hat: np.ndarray
    q_ref: np.ndarray
    v_ref: np.ndarray
    a_ref: np.ndarray
    tau: np.ndarray
    joint_names: tuple[str, ...]
    info: dict[str, Any] = field(default_factory=dict)
    continuous_joints: tuple[bool, ...] = ()
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    joint_kinds: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in SERIES:
            object.__setattr__(self, name, _frozen(getattr(self, name)))
        extra = {str(k): _frozen(v) for k, v in dict(self.extra).items()}
        for name, arr in extra.items():
            if arr.shape != self.q.shape:
                raise ConfigError(
                    f"SimulationResult: extra series '{name}' has shape {arr.shape}, expected {self.q.shape}"
                )
        object.__setattr__(self, "extra", extra)
        if not self.continuous_joints:
            cont = tuple(k == "continuous" for k in self.joint_kinds) or (False,) * len(self.joint_names)
            object.__setattr__(self, "continuous_joints", cont)
        if not self.joint_kinds:
            kinds = tuple("continuous" if c else "revolute" for c in self.continuous_joints)
            object.__setattr__(self, "joint_kinds", kinds)

    @property
    def units(self) -> JointUnits:
        """The unit of each joint's quantities (:class:`~armtrack.models.units.JointUnits`)."""
        return JointUnits.of(self.joint_kinds)

    # ------------------------------------------------------------------ derived series
    def _wrap(self, d: np.ndarray) -> np.ndarray:
        mask = np.array(self.continuous_joints, dtype=bool)
        if mask.any():
            d = d.copy()
            d[:, mask] = (d[:, mask] + np.pi) % (2 * np.pi) - np.pi
        return d

    @property
    def tracking_error(self) -> np.ndarray:
        """z1 = q − q_d ``(T, nv)`` (rad); continuous joints wrapped to [−π, π)."""
        return self._wrap(self.q - self.q_ref)

    @property
    def velocity_error(self) -> np.ndarray:
        """Velocity estimation error q̃̇ = q̇ − q̂̇ ``(T, nv)`` (rad/s)."""
        return self.v - self.v_hat

    @property
    def n(self) -> int:
        return len(self.joint_names)

    def window(self, t0: float, t1: float = np.inf) -> SimulationResult:
        """The part of the run with ``t0 ≤ t ≤ t1``."""
        keep = (self.t >= t0 - 1e-12) & (self.t <= t1 + 1e-12)
        return self._take(keep)

    def resample(self, dt: float) -> SimulationResult:
        """The samples on the grid 0, dt, 2 dt, … (each grid time must be a sample time)."""
        _validation.real(dt, "resample: dt", "a positive number of seconds", minimum=0.0)
        grid = np.arange(0.0, self.t[-1] + 0.5 * dt, dt) if len(self.t) else np.empty(0)
        idx = np.searchsorted(self.t, grid - 1e-9)
        idx = np.clip(idx, 0, len(self.t) - 1)
        if len(grid) and np.max(np.abs(self.t[idx] - grid)) > 1e-9:
            raise ConfigError(f"resample: dt = {dt} s is not a multiple of the result's sample spacing")
        return self._take(idx)

    def every(self, m: int) -> SimulationResult:
        """Every ``m``-th sample from the first (m ≥ 1): the rows of a run whose period does not
        divide the spacing asked for (see :func:`armtrack.io.formats.stride`)."""
        m = _validation.integer(m, "every: m", minimum=1, expected="a whole number of samples ≥ 1")
        return self._take(np.arange(0, len(self.t), m))

    def thinned(self, dt: float, rate: float | None) -> SimulationResult:
        """The rows about ``dt`` (s) apart of a run at ``rate`` (Hz; None: continuous): the exact
        grid 0, dt, … when the period divides ``dt`` (:meth:`resample`), else every m-th sample
        (:meth:`every`, m from :func:`armtrack.io.formats.stride`)."""
        m = stride(dt, rate)
        return self.resample(dt) if m is None else self.every(m)

    def _take(self, idx: np.ndarray) -> SimulationResult:
        series = {k: getattr(self, k)[idx] for k in SERIES}
        return SimulationResult(
            **series, joint_names=self.joint_names, info=self.info, continuous_joints=self.continuous_joints,
            joint_kinds=self.joint_kinds, extra={k: v[idx] for k, v in self.extra.items()},
        )  # fmt: skip

    # ------------------------------------------------------------------ metrics
    def metrics(self, settle_time: float = 5.0, fit_floor: float = 1e-9) -> Metrics:
        """The figures of merit of :class:`Metrics` over ``t ≥ settle_time``.

        Raises:
            ConfigError: the window holds no sample (the run ends before ``settle_time``). The
                partial result of a diverged run (``info["diverged_at"]``) gets NaN window
                metrics instead, so that a batch's metrics list every run.
        """
        if len(self.t) == 0:
            raise ConfigError("metrics: the result holds no samples (an empty window?)")
        z = np.linalg.norm(self.tracking_error, axis=1)
        e = np.linalg.norm(self.velocity_error, axis=1)
        settle_time = _validation.real(settle_time, "settle_time", "the start of the metrics window in s")
        win = self.t >= settle_time - 1e-12
        diverged = self.info.get("diverged_at") is not None
        if not win.any() and not diverged:
            raise ConfigError(
                f"metrics: the window t ≥ settle_time = {settle_time:g} s holds no sample: the run ends at "
                f"t = {self.t[-1]:g} s; pass settle_time ≤ {self.t[-1]:g} (e.g. half the run) or simulate longer"
            )
        rate, fit_window = _fit_rate(self.t, z, fit_floor)
        empty = not win.any()  # the partial result of a run that diverged before settle_time: NaN
        return Metrics(
            settle_time=float(settle_time),
            max_tracking_error=np.nan if empty else float(z[win].max()),
            rms_tracking_error=np.nan if empty else float(np.sqrt(np.mean(z[win] ** 2))),
            max_velocity_error=np.nan if empty else float(e[win].max()),
            convergence_rate=rate,
            fit_window=fit_window,
            peak_torque={j: float(np.abs(self.tau[:, i]).max()) for i, j in enumerate(self.joint_names)},
        )

    # ------------------------------------------------------------------ export
    def csv_header(self) -> list[str]:
        """The CSV's column names (see :func:`csv_header`), then ``name[joint]`` of each extra series."""
        return csv_header(self.joint_names) + [f"{k}[{j}]" for k in self.extra for j in self.joint_names]

    def to_csv(self, path: str | Path, *, overwrite: bool = False) -> Path:
        """Write ``t`` then, per joint j, ``q[j], q_ref[j], v[j], v_hat[j], tau[j]``, then the
        extra series (``name[j]`` per joint) (atomically: a temporary file renamed once whole,
        see :func:`armtrack.io.outputs.atomic_file`)."""
        path = Path(path)
        with atomic_file(path, overwrite=overwrite, mode="w") as fh:
            self.write_csv(fh)
        return path

    def write_csv(self, fh) -> None:
        """The CSV of :meth:`to_csv` into the text file object ``fh`` (opened with ``newline=""``)."""
        cols = [self.t[:, None]]
        for i in range(self.n):
            cols.append(np.stack([getattr(self, f)[:, i] for f in CSV_FIELDS], axis=1))
        cols.extend(self.extra.values())
        table = np.concatenate(cols, axis=1)
        writer = csv.writer(fh)
        writer.writerow(self.csv_header())
        writer.writerows([f"{x:.10g}" for x in row] for row in table)

    def to_dict(self) -> dict[str, Any]:
        """Plain lists and dicts (JSON-ready)."""
        d: dict[str, Any] = {k: getattr(self, k).tolist() for k in SERIES}
        d["joint_names"] = list(self.joint_names)
        d["continuous_joints"] = list(self.continuous_joints)
        d["info"] = self.info
        if self.extra:
            d["extra"] = {k: v.tolist() for k, v in self.extra.items()}
        return d

    def to_json(self, path: str | Path, *, overwrite: bool = False) -> Path:
        """Write :meth:`to_dict` as JSON (atomically, as :meth:`to_csv`)."""
        path = Path(path)
        with atomic_file(path, overwrite=overwrite, mode="w") as fh:
            fh.write(json.dumps(self.to_dict()))
        return path

    def to_pandas(self, layout: str = "wide"):
        """A pandas DataFrame, ``"wide"`` (a row per sample, columns ``t``, ``q[joint]``, …) or
        ``"long"`` (a row per sample and joint); see :mod:`armtrack.io.tables`."""
        from armtrack.io.tables import result_frame

        return result_frame(self, layout)

    def to_parquet(self, path: str | Path, *, layout: str = "wide", overwrite: bool = False) -> Path:
        """Write :meth:`to_pandas` to a Parquet file (pyarrow)."""
        from armtrack.io.tables import result_frame, write_parquet

        return write_parquet(result_frame(self, layout), path, overwrite=overwrite)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SimulationResult:
        """The inverse of :meth:`to_dict`."""
        missing = [k for k in (*SERIES, "joint_names") if k not in d]
        if missing:
            raise ConfigError(f"SimulationResult.from_dict: missing {missing}; expected the keys of to_dict()")
        series: dict[str, Any] = {k: np.asarray(d[k], dtype=float) for k in SERIES}
        return cls(
            **series,
            joint_names=tuple(d["joint_names"]),
            info=dict(d.get("info", {})),
            continuous_joints=tuple(d.get("continuous_joints", ())),
            extra={k: np.asarray(v, dtype=float) for k, v in dict(d.get("extra", {})).items()},
        )


def _frozen(arr: object) -> np.ndarray:
    """A read-only float64 array: kept as given when it already is one, else a copy."""
    if not (isinstance(arr, np.ndarray) and arr.dtype == np.float64 and not arr.flags.writeable):
        arr = np.array(arr, dtype=float)
        arr.setflags(write=False)
    return arr


def csv_header(joint_names: Sequence[str]) -> list[str]:
    """``t`` then, per joint j, ``q[j], q_ref[j], v[j], v_hat[j], tau[j]``."""
    return ["t"] + [f"{f}[{j}]" for j in joint_names for f in CSV_FIELDS]


def _fit_rate(t: np.ndarray, z: np.ndarray, floor: float) -> tuple[float, tuple[float, float]]:
    """Least-squares slope of log‖z1‖ from its peak until it first drops below ``floor`` or
    ``PLATEAU_FACTOR`` × its level over the last 10 % of the run (see :class:`Metrics`)."""
    if len(t) < 10:
        return float("nan"), (float("nan"), float("nan"))
    start = int(np.argmax(z))
    tail = z[t >= t[-1] - 0.1 * (t[-1] - t[0])]
    level = max(floor, PLATEAU_FACTOR * float(tail.max()))
    below = np.flatnonzero(z[start:] <= level)
    stop = start + (int(below[0]) if below.size else len(z) - start)
    if stop - start < 10:
        return float("nan"), (float(t[start]), float(t[max(stop - 1, start)]))
    tt, lz = t[start:stop], np.log(z[start:stop])
    slope = np.polyfit(tt, lz, 1)[0]
    return float(-slope), (float(tt[0]), float(tt[-1]))


def robot_kinds(robot: Any) -> tuple[str, ...]:
    """The type of each moving joint of ``robot`` (velocity order), for :attr:`SimulationResult.joint_kinds`."""
    return tuple(j.kind for j in robot.joints)
