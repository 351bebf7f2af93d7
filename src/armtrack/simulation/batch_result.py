"""``BatchResult``: the time series of N closed-loop runs simulated in lockstep."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from armtrack.simulation.result import SERIES, Metrics, SimulationResult

#: the per-run series of a batch, each ``(N, T, nv)``
RUN_SERIES = SERIES[1:]


@dataclass(frozen=True)
class BatchResult:
    """N runs of the sampled closed loop; run index first, then time, then joint.

    Positions are joint coordinates, as in :class:`~armtrack.simulation.SimulationResult`.
    A run that diverged stops at its divergence: its ``q, v, q_hat, v_hat, tau`` rows from
    ``n_samples[i]`` on are NaN (the reference is given for every sample).

    Attributes:
        t: recorded sample times (s), ``(T,)``, common to all runs.
        q, v, q_hat, v_hat, tau: per-run series, ``(N, T, nv)`` (rad, rad/s, N·m).
        q_ref, v_ref, a_ref: per-run reference, ``(N, T, nv)`` (a read-only broadcast view
            when all runs share one trajectory).
        diverged: ``(N,)`` bool, which runs diverged.
        diverged_at: ``(N,)`` simulated time (s) at which each run diverged, NaN for the others.
        diverged_joint: per run, the first offending joint's name (``None`` if none, or if
            the observer state became NaN/inf).
        n_samples: ``(N,)`` number of recorded samples of each run (``T`` unless diverged).
        joint_names: names of the nv joints.
        continuous_joints: per joint, whether it is continuous (unwrapped angle).
        joint_kinds: per joint, its type (``"revolute"``, ``"continuous"``, ``"prismatic"``): its units.
        info: JSON-ready description of what all runs share (robot, rate, integrator, ...).
        run_info: per run, the JSON-ready gains and initial state.
        wall_time: wall-clock seconds spent in the lockstep loop.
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
    diverged: np.ndarray
    diverged_at: np.ndarray
    diverged_joint: tuple[str | None, ...]
    n_samples: np.ndarray
    joint_names: tuple[str, ...]
    continuous_joints: tuple[bool, ...]
    info: dict[str, Any] = field(default_factory=dict)
    run_info: tuple[dict[str, Any], ...] = ()
    wall_time: float = float("nan")
    joint_kinds: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        for name in (*SERIES, "diverged", "diverged_at", "n_samples"):
            arr = getattr(self, name)
            if arr.flags.writeable:
                arr.setflags(write=False)

    @property
    def n_runs(self) -> int:
        """Number of runs N."""
        return int(self.q.shape[0])

    @property
    def robot_seconds(self) -> float:
        """Simulated time summed over the runs (s); a diverged run counts up to its divergence."""
        t_final = float(self.info.get("t_final", self.t[-1] if len(self.t) else 0.0))
        return float(np.where(self.diverged, self.diverged_at, t_final).sum())

    @property
    def robot_seconds_per_second(self) -> float:
        """Simulated robot-seconds per wall-clock second of the lockstep loop."""
        return self.robot_seconds / self.wall_time

    def run(self, i: int) -> SimulationResult:
        """Run ``i`` as a :class:`~armtrack.simulation.SimulationResult` (up to its divergence)."""
        if not -self.n_runs <= int(i) < self.n_runs:
            raise IndexError(f"run index {i} out of range for a batch of {self.n_runs} runs")
        i = int(i) % self.n_runs
        n = int(self.n_samples[i])
        info = {**self.info, **self.run_info[i]} if self.run_info else dict(self.info)
        if self.diverged[i]:
            info["diverged_at"] = float(self.diverged_at[i])
        series = {k: getattr(self, k)[i, :n] for k in RUN_SERIES}
        return SimulationResult(
            t=self.t[:n],
            **series,
            joint_names=self.joint_names,
            info=info,
            continuous_joints=self.continuous_joints,
            joint_kinds=self.joint_kinds,
        )

    def runs(self) -> list[SimulationResult]:
        """Every run, in order (see :meth:`run`)."""
        return [self.run(i) for i in range(self.n_runs)]

    def metrics(self, settle_time: float = 5.0, fit_floor: float = 1e-9) -> list[Metrics]:
        """:meth:`SimulationResult.metrics` of every run (a diverged run: over what it computed)."""
        return [self.run(i).metrics(settle_time, fit_floor) for i in range(self.n_runs)]

    def summary(self) -> dict[str, Any]:
        """A JSON-ready digest: counts, divergence times and the throughput."""
        return {
            "n_runs": self.n_runs,
            "n_diverged": int(self.diverged.sum()),
            "diverged_at": [None if np.isnan(x) else float(x) for x in self.diverged_at],
            "wall_time": float(self.wall_time),
            "robot_seconds_per_second": float(self.robot_seconds_per_second),
        }

    def to_pandas(self, layout: str = "wide"):
        """A pandas DataFrame of every run, column ``run`` first, in the ``"wide"`` or ``"long"``
        layout of :meth:`SimulationResult.to_pandas`; see :mod:`armtrack.io.tables`."""
        from armtrack.io.tables import batch_frame

        return batch_frame(self, layout)

    def to_parquet(self, path: str | Path, *, layout: str = "wide", overwrite: bool = False) -> Path:
        """Write :meth:`to_pandas` to a Parquet file (pyarrow)."""
        from armtrack.io.tables import batch_frame, write_parquet

        return write_parquet(batch_frame(self, layout), path, overwrite=overwrite)
