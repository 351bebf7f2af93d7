"""Rest-to-rest quintic point-to-point motion."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armtrack.errors import TrajectoryError
from armtrack.trajectories.base import Triple, _interval, _padded, _scalar, _Vectorised, _vectors

_PEAK = 30.0 / 16.0  # max of p(s) = 30 s² (1 − s)², at s = 1/2


def _p(s: np.ndarray) -> np.ndarray:
    return 30.0 * s**2 * (1.0 - s) ** 2


@dataclass(frozen=True, eq=False)
class Quintic(_Vectorised):
    """Rest-to-rest quintic from ``q_start`` to ``q_goal`` in ``duration`` seconds.

    With ``Δ = q_goal − q_start``, ``T = duration`` and
    ``s = clip((t − t_start) / T, 0, 1)``::

        q_d(t) = q_start + Δ (10 s³ − 15 s⁴ + 6 s⁵)
        q̇_d(t) = Δ / T   (30 s² − 60 s³ + 30 s⁴)
        q̈_d(t) = Δ / T²  (60 s − 180 s² + 120 s³)    (zero outside the motion)

    Velocity and acceleration vanish at both ends, so holding ``q_start`` before
    ``t_start`` and ``q_goal`` after ``t_start + T`` keeps the reference C².

    Args:
        q_start, q_goal: rad, scalar or shape ``(n,)`` (broadcast, stored read-only).
        duration: s, ``> 0``.
        t_start: s, time the motion begins.
    """

    q_start: np.ndarray
    q_goal: np.ndarray
    duration: float
    t_start: float = 0.0

    def __post_init__(self) -> None:
        owner = type(self).__name__
        for name, value in _vectors(owner, q_start=self.q_start, q_goal=self.q_goal).items():
            object.__setattr__(self, name, value)
        duration = _scalar(self.duration, "duration", owner)
        if duration <= 0:
            raise TrajectoryError(f"Quintic: duration must be > 0 s, got {duration}")
        object.__setattr__(self, "duration", duration)
        object.__setattr__(self, "t_start", _scalar(self.t_start, "t_start", owner))

    @property
    def n(self) -> int:
        return self.q_start.shape[0]

    @property
    def t_end(self) -> float:
        """Time the motion ends, ``t_start + duration`` (s)."""
        return self.t_start + self.duration

    def _phase(self, t: float | np.ndarray) -> np.ndarray:
        return np.clip((np.asarray(t, dtype=float) - self.t_start) / self.duration, 0.0, 1.0)

    def _at(self, t: np.ndarray) -> Triple:
        s = self._phase(t)[..., None]
        d, T = self.q_goal - self.q_start, self.duration
        q = self.q_start + d * (s**3 * (10.0 - 15.0 * s + 6.0 * s**2))
        qd = d / T * _p(s)
        qdd = d / T**2 * (60.0 * s * (1.0 - s) * (1.0 - 2.0 * s))
        return q, qd, qdd

    def velocity_bound(self, t0: float, t1: float) -> float:
        """Exact: ``‖q̇_d(t)‖ = ‖Δ‖ / T · p(s)`` with ``p(s) = 30 s² (1 − s)²``, whose
        maximum ``30/16`` is at ``s = 1/2``; otherwise the larger end value."""
        t0, t1 = _interval(t0, t1)
        s0, s1 = self._phase(t0), self._phase(t1)
        peak = _PEAK if s0 <= 0.5 <= s1 else max(_p(s0), _p(s1))
        return _padded(np.linalg.norm(self.q_goal - self.q_start) / self.duration * peak)
