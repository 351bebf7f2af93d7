"""The region of attraction observed in simulation, next to the certified one.

Initial states are drawn at growing distances d from the reference, in the paper's error
coordinates at t = 0,

    (z1, z2, q̃̇) = d · u,   u uniform on the unit sphere of R^{3n},

and converted to (q0, q̇0, q̂0) by inverting eqs. (7), (10), (11), (15):

    q0 = q_d(0) ⊕ z1,   q̇0 = z2 + q̇_d(0) − Λ1 z1,   q̂0 = q0 ⊖ L_d⁻¹ (q̇0 − q̃̇ − q̇_d(0)).

Each is simulated and labelled by how ‖z1‖ behaves at the horizon T:

* *converged*: ‖z1(T)‖ < ``tol``;
* *still converging*: not yet below ``tol`` but decaying: the rate fitted to log‖z1‖ over the
  second half of the run exceeds ``MIN_RATE`` and ‖z1(T)‖ < ‖z1(T/2)‖;
* *diverged*: a :class:`~armtrack.errors.DivergenceError` was raised, or ‖z1‖ is not decaying.

Unless given, T is chosen from the rate λ measured on a pilot run (the smallest distance): the
time the largest distance needs to fall to ``tol`` at that rate, ln(d_max / tol) / λ, times
``HORIZON_MARGIN``, within ``HORIZON_RANGE``. The V0 (eq. 16) of every sample is kept, so the
outcomes can be read against the certified level set V < V0_max.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

import armtrack._validation as _validation
from armtrack.errors import ConfigError, DivergenceError
from armtrack.gains import GainSet, ValidatedGainSet
from armtrack.io import progress as _progress
from armtrack.parts.controllers import BacksteppingController
from armtrack.parts.observers import LinearVelocityObserver
from armtrack.robot import Robot
from armtrack.simulation import simulate
from armtrack.trajectories import Trajectory

from .conditions import lyapunov_V

DEFAULT_DISTANCES = (0.1, 0.3, 1.0, 3.0, 10.0)
#: a run whose log‖z1‖ decays faster than this over its second half (1/s) is "still converging"
MIN_RATE = 0.05
#: the automatic horizon: HORIZON_MARGIN × ln(d_max / tol) / λ, clipped to HORIZON_RANGE (s)
HORIZON_MARGIN = 1.5
HORIZON_RANGE = (3.0, 60.0)
#: the three outcomes, as summaries and plots label them
LABELS = {
    "converged": "converged: ‖z1(T)‖ < tol",
    "converging": "still converging at T: ‖z1‖ decaying, not yet < tol",
    "diverged": "diverged, or ‖z1‖ not decaying",
}


@dataclass(frozen=True)
class EmpiricalRegion:
    """Outcome of :func:`empirical_region`.

    Attributes:
        distances: ``(D,)`` the norms ‖(z1, z2, q̃̇)‖ sampled.
        V0: ``(D, S)`` V (eq. 16) of each initial state.
        converged: ``(D, S)`` bool, ‖z1(T)‖ < tol; ``final_error`` ``(D, S)`` ‖z1(T)‖ (rad; inf
            if a DivergenceError was raised).
        converging: ``(D, S)`` bool, still converging at the horizon (see the module docstring).
        diverged: ``(D, S)`` bool, diverged or not decaying.
        rate: ``(D, S)`` the rate fitted to log‖z1‖ over the second half of each run (1/s).
        fraction: ``(D,)`` fraction converged per distance.
        tol, t_final, mode, seed: the settings (``t_final`` is the horizon T used).
        horizon_rate: the pilot run's rate λ that T was chosen from (NaN if T was given).
    """

    robot: str
    gains: ValidatedGainSet = field(repr=False)
    distances: np.ndarray
    V0: np.ndarray = field(repr=False)
    converged: np.ndarray = field(repr=False)
    diverged: np.ndarray = field(repr=False)
    final_error: np.ndarray = field(repr=False)
    fraction: np.ndarray
    tol: float
    t_final: float
    mode: str
    seed: int
    # None (the default) is filled in by __post_init__: no run converging, no rate
    converging: np.ndarray = field(default=None, repr=False)  # type: ignore[arg-type]
    rate: np.ndarray = field(default=None, repr=False)  # type: ignore[arg-type]
    horizon_rate: float = float("nan")

    def __post_init__(self) -> None:
        if self.converging is None:
            object.__setattr__(self, "converging", np.zeros_like(self.converged))
        if self.rate is None:
            object.__setattr__(self, "rate", np.full(self.converged.shape, np.nan))

    @property
    def fraction_converging(self) -> np.ndarray:
        """``(D,)`` fraction still converging at the horizon, per distance."""
        return self.converging.mean(axis=1)

    @property
    def fraction_diverged(self) -> np.ndarray:
        """``(D,)`` fraction diverged (or not decaying), per distance."""
        return self.diverged.mean(axis=1)

    @property
    def _smallest_failed_V0(self) -> float:
        failed = self.V0[self.diverged]
        return float(failed.min()) if failed.size else np.inf

    @property
    def largest_V0_all_converged(self) -> float:
        """The largest V0 below which every sample converged (0 if the smallest did not)."""
        values = self.V0
        failed = values[~self.converged]
        limit = failed.min() if failed.size else np.inf
        below = values[values < limit]
        return float(below.max()) if below.size else 0.0

    def to_dict(self) -> dict:
        finite = lambda rows: [[x if np.isfinite(x) else None for x in row] for row in rows]  # noqa: E731
        return {
            "robot": self.robot,
            "gains": self.gains.to_dict(),
            "distances": self.distances.tolist(),
            "V0": self.V0.tolist(),
            "labels": dict(LABELS),
            "converged": self.converged.tolist(),
            "converging": self.converging.tolist(),
            "diverged": self.diverged.tolist(),
            "final_error": [[e if np.isfinite(e) else "inf" for e in row] for row in self.final_error.tolist()],
            "rate": finite(self.rate.tolist()),
            "fraction_converged": self.fraction.tolist(),
            "fraction_converging": self.fraction_converging.tolist(),
            "fraction_diverged": self.fraction_diverged.tolist(),
            "largest_V0_all_converged": self.largest_V0_all_converged,
            "tol": self.tol,
            "t_final": self.t_final,
            "horizon_rate": self.horizon_rate if np.isfinite(self.horizon_rate) else None,
            "mode": self.mode,
            "seed": self.seed,
        }

    def summary(self) -> str:
        measured = np.isfinite(self.horizon_rate)
        chosen = f", chosen from the measured rate {self.horizon_rate:.3g} 1/s" if measured else ""
        lines = [
            f"Observed region ({self.mode} simulation, horizon T = {self.t_final:.3g} s{chosen}; "
            f"tol = {self.tol:g} rad):",
            *(f"  {label}" for label in LABELS.values()),
        ]
        shares = (self.fraction, self.fraction_converging, self.fraction_diverged)
        for d, f, c, x, v in zip(self.distances, *shares, self.V0, strict=True):
            lines.append(
                f"  ‖(z1, z2, q̃̇)‖ = {d:g}: {100 * f:5.1f}% converged, {100 * c:5.1f}% still converging, "
                f"{100 * x:5.1f}% diverged   (V0 from {v.min():.4g} to {v.max():.4g})"
            )
        if not self.diverged.any():
            lines.append(f"  no sample diverged (largest V0 {self.V0.max():.4g})")
        else:
            v = self._smallest_failed_V0
            lines.append(f"  every sample with V0 < {v:.4g} converged or is converging ({v:.4g}: the smallest "
                         "V0 of one that diverged)")  # fmt: skip
        return "\n".join(lines)


def initial_state_from_errors(
    robot: Robot, trajectory: Trajectory, gains: ValidatedGainSet, z1: np.ndarray, z2: np.ndarray, qt_dot: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q0 ``(nq,)``, q̇0 ``(nv,)``, q̂0 ``(nq,)``) whose error coordinates at t = 0 are the given
    z1 (rad), z2, q̃̇ (rad/s) (the inverse of :func:`~armtrack.analysis.error_coordinates`)."""
    th_d, v_d, _ = trajectory.evaluate(0.0)
    q_d = robot.to_configuration(th_d)
    q0 = robot.integrate(q_d, z1)
    v0 = z2 + v_d - gains.Lambda1.matrix @ z1
    e = np.linalg.solve(gains.L_d.matrix, v0 - qt_dot - v_d)  # q0 ⊖ q̂0
    q_hat0 = robot.integrate(q0, -e)
    return q0, v0, q_hat0


def _checked_distances(distances: object) -> np.ndarray:
    """The distances d ``(D,)`` as finite numbers ≥ 0 (rad, rad/s), at least one."""
    try:
        dist = np.array(distances, dtype=float).ravel()
    except (TypeError, ValueError):
        dist = np.array([np.nan])
    if dist.size == 0 or not np.all(np.isfinite(dist)) or np.any(dist < 0):
        raise ConfigError(f"distances must be finite numbers ≥ 0, got {distances!r}")
    return dist


def _sampled_states(
    robot: Robot, trajectory: Trajectory, gs: ValidatedGainSet, radii: Sequence[float], seed: int
) -> tuple[list, np.ndarray]:
    """One initial state per radius: errors (z1, z2, q̃̇), each ``(nv,)``, in a direction drawn
    from one generator seeded by ``seed`` (in order), scaled to that norm; and V0 of eq. (16)
    at each ``(N,)``."""
    n = robot.nv
    rng = np.random.default_rng(seed)
    states, V0 = [], np.empty(len(radii))
    for k, radius in enumerate(radii):
        u = rng.normal(size=3 * n)
        u *= radius / np.linalg.norm(u)
        states.append(initial_state_from_errors(robot, trajectory, gs, u[:n], u[n : 2 * n], u[2 * n :]))
        V0[k] = lyapunov_V(robot, trajectory, gs.Lambda1, gs.L_d, *states[-1])
    return states, V0


def _horizon(
    robot: Robot,
    trajectory: Trajectory,
    gs: ValidatedGainSet,
    mode: str,
    simulate_kwargs: dict,
    state: tuple,
    dist: np.ndarray,
    tol: float,
) -> tuple[float, float]:
    """The convergence rate (1/s) of a pilot run from ``state`` and the horizon T (s) it implies."""
    pilot = _RegionJob(robot, trajectory, gs, HORIZON_RANGE[0], mode, dict(simulate_kwargs))
    horizon_rate = pilot.rate(state)
    return horizon_rate, choose_horizon(horizon_rate, float(dist.max()), tol)


def _labelled(
    robot: str,
    gs: ValidatedGainSet,
    dist: np.ndarray,
    V0: np.ndarray,
    outcome: np.ndarray,
    meta: dict,
    horizon_rate: float,
) -> EmpiricalRegion:
    """Each run labelled from its outcome ``(N, 3)`` (‖z1(T)‖, tail rate, ‖z1(T/2)‖): converged
    (‖z1(T)‖ < tol), still converging, or diverged; arrays ``(D, samples)`` like ``V0``."""
    shape = V0.shape
    final, rate, halfway = (outcome[:, c].reshape(shape) for c in range(3))
    converged = final < meta["tol"]
    converging = ~converged & np.isfinite(final) & (rate > MIN_RATE) & (final < halfway)
    return EmpiricalRegion(
        robot=robot,
        gains=gs,
        distances=dist,
        V0=V0,
        converged=converged,
        diverged=~(converged | converging),
        final_error=final,
        fraction=converged.mean(axis=1),
        converging=converging,
        rate=rate,
        horizon_rate=horizon_rate,
        **meta,
    )


def empirical_region(
    robot: Robot,
    trajectory: Trajectory,
    gains: object,
    distances: Sequence[float] = DEFAULT_DISTANCES,
    samples_per_distance: int = 8,
    seed: int = 0,
    t_final: float | None = None,
    mode: str = "continuous",
    progress: bool = True,
    *,
    tol: float = 1e-3,
    executor: str | None = None,
    workers: int | None = None,
    **simulate_kwargs,
) -> EmpiricalRegion:
    """Sample initial states at each distance, simulate them, and label each outcome.

    This is a parameter study (see :mod:`armtrack.study`): a grid over the axes ``distance``
    and ``sample`` (distance slowest), each point's initial state drawn in run order from one
    generator seeded by ``seed``, the runs cut into chunks of :data:`CHUNK` and simulated where
    ``executor`` says. The numbers do not depend on where the runs go.

    Args:
        robot, trajectory: the arm and its reference.
        gains: a :class:`GainSet`, a :class:`~armtrack.analysis.GainDesign`, a mapping
            ``{"Lambda1", "K1", "L_d"}`` or a triple.
        distances: norms d of (z1, z2, q̃̇) (rad, rad/s) to sample at.
        samples_per_distance: random directions per distance (seeded by ``seed``).
        t_final: the horizon T (s) of each run; ``None`` chooses it from a pilot run's rate (see
            the module docstring). ``mode``: ``"continuous"`` or ``"sampled"``.
        progress: show a progress line on stderr.
        tol: ‖z1(T)‖ below this (rad) counts as converged.
        executor: ``None`` (this process, default), ``"local"`` (``workers`` processes) or
            ``"dask"`` (a local cluster of ``workers`` processes), as in ``armtrack sweep``.
        simulate_kwargs: passed to :func:`armtrack.simulate` (e.g. ``rate``, ``rtol``).
    """
    trajectory.check_size(robot.nv, f"robot '{robot.name}'")
    gs = GainSet.coerce(gains, robot.nv)
    dist = _checked_distances(distances)
    n_s = _validation.integer(samples_per_distance, "samples_per_distance", minimum=1)
    seed = _validation.seed(seed)
    if t_final is not None:
        t_final = _validation.real(t_final, "t_final", minimum=0.0, expected="a positive number of seconds")
    tol = _validation.real(tol, "tol", minimum=0.0, expected="a positive distance (rad)")
    points = [{"distance": i, "sample": s} for i, s in itertools.product(range(dist.size), range(n_s))]
    states, V0 = _sampled_states(robot, trajectory, gs, [dist[p["distance"]] for p in points], seed)
    horizon_rate = float("nan")
    if t_final is None:  # a pilot run from the smallest distance measures the rate
        k = next(i for i, p in enumerate(points) if p["distance"] == int(np.argmin(dist)))
        horizon_rate, t_final = _horizon(robot, trajectory, gs, mode, simulate_kwargs, states[k], dist, tol)
    job = _RegionJob(robot, trajectory, gs, t_final, mode, dict(simulate_kwargs))
    report = _progress.resolve(progress, f"empirical region {robot.name}")
    outcome = _run(job, states, executor, workers, report)  # (N, 3): ‖z1(T)‖, tail rate, ‖z1(T/2)‖
    meta = {"tol": float(tol), "t_final": float(t_final), "mode": mode, "seed": int(seed)}
    return _labelled(robot.name, gs, dist, V0.reshape(dist.size, n_s), outcome, meta, float(horizon_rate))


#: runs per task when empirical_region is given an executor
CHUNK = 4


@dataclass(frozen=True)
class _RegionJob:
    """What every run of an empirical region shares (sent to the workers once per chunk)."""

    robot: Robot
    trajectory: Trajectory
    gains: ValidatedGainSet
    t_final: float
    mode: str
    simulate_kwargs: dict

    def _simulate(self, state: tuple[np.ndarray, np.ndarray, np.ndarray]):
        ctrl = BacksteppingController(self.robot, self.gains.Lambda1, self.gains.K1)
        obs = LinearVelocityObserver(self.robot, self.gains.L_d)
        q0, v0, q_hat0 = state
        return simulate(
            self.robot, self.trajectory, ctrl, obs, t_final=self.t_final, mode=self.mode, q0=q0, v0=v0,
            q_hat0=q_hat0, **{"check_limits": False, **self.simulate_kwargs},  # samples may leave the limits
        )  # fmt: skip

    def outcome(self, state: tuple[np.ndarray, np.ndarray, np.ndarray]) -> tuple[float, float, float]:
        """(‖z1(T)‖, the rate of log‖z1‖ over the second half, ‖z1(T/2)‖); (inf, nan, nan) if it diverged."""
        try:
            res = self._simulate(state)
        except DivergenceError:
            return float("inf"), float("nan"), float("nan")
        z = np.linalg.norm(res.tracking_error, axis=1)
        halfway = z[min(len(z) - 1, int(np.searchsorted(res.t, 0.5 * res.t[-1])))]
        return float(z[-1]), tail_rate(res.t, z), float(halfway)

    def rate(self, state: tuple[np.ndarray, np.ndarray, np.ndarray]) -> float:
        """The convergence rate of the run from ``state`` (1/s), NaN if it diverged."""
        try:
            return self._simulate(state).metrics(0.0).convergence_rate
        except DivergenceError:
            return float("nan")


def _region_chunk(item: tuple[_RegionJob, int, list]) -> tuple[int, list[tuple[float, float, float]]]:
    job, start, states = item
    return start, [job.outcome(s) for s in states]


def _run(job: _RegionJob, states: list, executor: str | None, workers: int | None, report) -> np.ndarray:
    """The outcome of every run, ``(N, 3)`` in run order: in this process, or chunks on an executor."""
    out = np.empty((len(states), 3))
    if executor is None:
        for k, state in enumerate(states):
            out[k] = job.outcome(state)
            if report:
                report((k + 1) / len(states))
        return out
    from armtrack.simulation.executors import make_executor

    items = [(job, k, states[k : k + CHUNK]) for k in range(0, len(states), CHUNK)]
    done = 0
    for start, outcomes in make_executor(executor, workers=workers).map(_region_chunk, items):
        out[start : start + len(outcomes)] = outcomes
        done += len(outcomes)
        if report:
            report(done / len(states))
    return out


def choose_horizon(rate: float, distance: float, tol: float) -> float:
    """HORIZON_MARGIN × ln(distance / tol) / rate (s), within HORIZON_RANGE; the longest if
    ``rate`` is not a positive number."""
    lo, hi = HORIZON_RANGE
    if not (np.isfinite(rate) and rate > 0):
        return hi
    need = HORIZON_MARGIN * np.log(max(distance, tol) / tol) / rate
    return float(np.clip(need, lo, hi))


def tail_rate(t: np.ndarray, z: np.ndarray) -> float:
    """−slope of the least-squares line through log z over the second half of the run (1/s)."""
    tail = (t >= 0.5 * t[-1]) & (z > 0)
    if tail.sum() < 3:
        return float("nan")
    return float(-np.polyfit(t[tail], np.log(z[tail]), 1)[0])
