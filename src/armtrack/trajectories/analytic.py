"""Closed-form references: exponential approach, sinusoids and the paper's two cases."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from armtrack.errors import TrajectoryError
from armtrack.trajectories.base import (
    Trajectory,
    Triple,
    _interval,
    _padded,
    _Vectorised,
    _vectors,
)


@dataclass(frozen=True, eq=False)
class ExponentialApproach(_Vectorised):
    """Exponential approach to a set point, per joint ``j``::

        q_d,j(t)  = target_j + (start_j − target_j) e^(−rate_j t)
        q̇_d,j(t)  = −rate_j (start_j − target_j) e^(−rate_j t)
        q̈_d,j(t)  = rate_j² (start_j − target_j) e^(−rate_j t)

    Args:
        start: ``q_d(0)``, rad, scalar or shape ``(n,)``.
        target: the limit as ``t → ∞``, rad, scalar or shape ``(n,)``.
        rate: decay rate, 1/s, ``> 0``, scalar or shape ``(n,)``.

    All three are broadcast to a common shape ``(n,)`` (stored read-only). The paper's
    Case 1 is ``start=0, target=1.25, rate=1``.
    """

    start: np.ndarray
    target: np.ndarray
    rate: np.ndarray

    def __post_init__(self) -> None:
        arrays = _vectors(type(self).__name__, start=self.start, target=self.target, rate=self.rate)
        if np.any(arrays["rate"] <= 0):
            raise TrajectoryError(f"ExponentialApproach: rate must be > 0 (1/s), got {arrays['rate']!r}")
        for name, value in arrays.items():
            object.__setattr__(self, name, value)

    @property
    def n(self) -> int:
        return self.start.shape[0]

    def _at(self, t: np.ndarray) -> Triple:
        t = np.asarray(t)[..., None]
        d = (self.start - self.target) * np.exp(-self.rate * t)
        return self.target + d, -self.rate * d, self.rate**2 * d

    def velocity_bound(self, t0: float, t1: float) -> float:
        """Exact: every ``|q̇_d,j|`` decreases with ``t``, so the maximum of ``‖q̇_d‖`` is at ``t0``."""
        t0, _ = _interval(t0, t1)
        return _padded(np.linalg.norm(self.evaluate(t0)[1]))


@dataclass(frozen=True, eq=False)
class Sinusoid(_Vectorised):
    """Sinusoid per joint ``j``, with ``ω_j = 2π frequency_j``::

        q_d,j(t) = offset_j + amplitude_j sin(ω_j t + phase_j)
        q̇_d,j(t) = amplitude_j ω_j cos(ω_j t + phase_j)
        q̈_d,j(t) = −amplitude_j ω_j² sin(ω_j t + phase_j)

    Args:
        offset: rad; amplitude: rad; frequency: Hz; phase: rad. Each a scalar or shape
            ``(n,)``, broadcast to a common ``(n,)`` (stored read-only).

    The paper's Case 2 (``q_d = sin t``) is ``amplitude=1, frequency=1/(2π)``.
    """

    offset: np.ndarray
    amplitude: np.ndarray
    frequency: np.ndarray
    phase: np.ndarray = 0.0  # type: ignore[assignment]
    #: (ω, a ω, −a ω²) of :meth:`_at`, computed once in __post_init__ (not a parameter)
    _coef: tuple[np.ndarray, np.ndarray, np.ndarray] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        arrays = _vectors(
            type(self).__name__,
            offset=self.offset,
            amplitude=self.amplitude,
            frequency=self.frequency,
            phase=self.phase,
        )
        for name, value in arrays.items():
            object.__setattr__(self, name, value)
        # the coefficients of _at, computed once (the same products, in the same order)
        w = 2.0 * np.pi * arrays["frequency"]
        object.__setattr__(self, "_coef", (w, self.amplitude * w, -self.amplitude * w**2))

    @property
    def n(self) -> int:
        return self.offset.shape[0]

    @property
    def omega(self) -> np.ndarray:
        """Angular frequencies ``2π frequency``, rad/s, shape ``(n,)``."""
        return 2.0 * np.pi * self.frequency

    def _at(self, t: np.ndarray) -> Triple:
        w, aw, naw2 = self._coef
        arg = w * np.asarray(t)[..., None]
        arg += self.phase
        s = np.sin(arg)
        c = np.cos(arg, out=arg)
        q = self.amplitude * s
        q += self.offset
        # the same numbers as offset + amplitude·s, aw·c, naw2·s, with three arrays fewer
        return q, np.multiply(aw, c, out=c), np.multiply(naw2, s, out=s)

    def velocity_bound(self, t0: float, t1: float) -> float:
        """``sqrt(Σ_j (|a_j ω_j| max_{[t0,t1]} |cos(ω_j t + φ_j)|)²)``.

        The per-joint maximum of ``|cos|`` is exact (1 if the phase passes a multiple of
        π in the interval, else the larger end value), so on intervals of at least half
        a period this is ``sqrt(Σ_j (2π f_j a_j)²)``; it is attained when all joints
        share frequency and phase.
        """
        t0, t1 = _interval(t0, t1)
        w = np.abs(self.omega)
        phase = np.where(self.omega < 0, -self.phase, self.phase)  # cos is even
        with np.errstate(invalid="ignore"):
            th0 = w * t0 + phase
            th1 = th0 + w * (t1 - t0)
            peak = np.ceil(th0 / np.pi) * np.pi <= th1
            ends = np.maximum(np.abs(np.cos(th0)), np.abs(np.cos(th1)))
            per_joint = np.where(w == 0, 0.0, np.abs(self.amplitude) * w * np.where(peak, 1.0, ends))
        return _padded(np.linalg.norm(per_joint))


PAPER_CASES = (1, 2)


def paper_case(case: int, n: int = 2) -> Trajectory:
    """The paper's reference for every one of ``n`` joints.

    * Case 1: ``q_d(t) = 1.25 − 1.25 e^(−t)`` rad (:class:`ExponentialApproach`).
    * Case 2: ``q_d(t) = sin t`` rad (:class:`Sinusoid`, frequency ``1/(2π)`` Hz).
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise TrajectoryError(f"paper_case: n must be a positive integer, got {n!r}")
    zeros, ones = np.zeros(n), np.ones(n)
    if case == 1 and not isinstance(case, bool):
        return ExponentialApproach(start=zeros, target=1.25 * ones, rate=ones)
    if case == 2 and not isinstance(case, bool):
        return Sinusoid(offset=zeros, amplitude=ones, frequency=ones / (2.0 * np.pi), phase=zeros)
    raise TrajectoryError(f"unknown paper case {case!r}; valid cases are {', '.join(map(str, PAPER_CASES))}")
