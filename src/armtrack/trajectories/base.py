"""The :class:`Trajectory` interface and the validation helpers shared by its families.

A trajectory gives the reference ``q_d(t)``, ``q̇_d(t)``, ``q̈_d(t)`` in joint coordinates
(radians, metres for prismatic joints; seconds), each of shape ``(n,)``; batches over
time have time along the first axis, shape ``(T, n)``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from armtrack.errors import TrajectoryError

Triple = tuple[np.ndarray, np.ndarray, np.ndarray]

BOUND_MARGIN = 1e-9
"""Relative margin every ``velocity_bound`` adds, so that round-off in evaluating ``q̇_d``
(or in the roots of a spline piece) can never put a sampled speed above the bound."""


class Trajectory(ABC):
    """A reference trajectory ``t ↦ (q_d, q̇_d, q̈_d)`` in joint coordinates.

    Attributes:
        n: number of joint coordinates.
        joint_names: optional names of the ``n`` coordinates, or ``None``.
    """

    joint_names: tuple[str, ...] | None = None

    @property
    @abstractmethod
    def n(self) -> int:
        """Number of joint coordinates."""

    @abstractmethod
    def evaluate(self, t: float) -> Triple:
        """Return fresh float arrays ``(q_d, q̇_d, q̈_d)``, each of shape ``(n,)``, at time ``t`` (s).

        Units: rad, rad/s, rad/s² (m, m/s, m/s² for prismatic joints).
        """

    def evaluate_many(self, ts: object) -> Triple:
        """Evaluate at every time of ``ts`` (shape ``(T,)``, s): three arrays of shape ``(T, n)``.

        This default loops over :meth:`evaluate`; the families override it with a
        vectorised version.
        """
        ts = _time_array(ts)
        rows = [self.evaluate(float(t)) for t in ts]
        if not rows:
            empty = np.empty((0, self.n))
            return empty, empty.copy(), empty.copy()
        return tuple(np.stack(col) for col in zip(*rows, strict=True))  # type: ignore[return-value]

    @abstractmethod
    def velocity_bound(self, t0: float, t1: float) -> float:
        """Return ``v_M >= max_{t ∈ [t0, t1]} ‖q̇_d(t)‖₂`` (rad/s).

        ``t0`` must be finite, ``t1 >= t0`` may be ``+inf`` (a bound for all ``t >= t0``).
        The families' values are exact maxima (or analytic bounds) times ``1 + BOUND_MARGIN``.
        """

    def check_size(self, n_expected: int, what: str = "the robot") -> None:
        """Raise :class:`TrajectoryError` unless ``n == n_expected``.

        ``what`` names the other side in the message, e.g. ``"robot 'panda'"``.
        """
        if self.n != n_expected:
            raise TrajectoryError(
                f"trajectory has {self.n} joints but {what} has {n_expected}; "
                f"build the trajectory with {n_expected} joint coordinates"
            )


class _Vectorised(Trajectory):
    """Base of the families whose formulas broadcast over time.

    Subclasses implement ``_at(t)``: ``t`` is a float array of shape ``()`` or ``(T,)``;
    the three returned arrays have shape ``t.shape + (n,)`` and are freshly allocated.
    """

    @abstractmethod
    def _at(self, t: np.ndarray) -> Triple: ...

    def evaluate(self, t: float) -> Triple:
        return self._at(np.asarray(float(t)))

    def evaluate_many(self, ts: object) -> Triple:
        return self._at(_time_array(ts))


def _time_array(ts: object) -> np.ndarray:
    """``ts`` as a 1-D float array of times (a scalar becomes one time)."""
    try:
        arr = np.atleast_1d(np.asarray(ts, dtype=float))
    except (TypeError, ValueError) as exc:
        raise TrajectoryError(f"times must be numeric, got {ts!r}") from exc
    if arr.ndim != 1:
        raise TrajectoryError(f"times must be a 1-D array of shape (T,), got shape {arr.shape}")
    return arr


def _interval(t0: float, t1: float) -> tuple[float, float]:
    """Validate the interval of :meth:`Trajectory.velocity_bound`."""
    t0, t1 = float(t0), float(t1)
    if not np.isfinite(t0) or np.isnan(t1) or t1 < t0:
        raise TrajectoryError(f"velocity_bound needs finite t0 <= t1 (t1 may be +inf), got t0={t0}, t1={t1}")
    return t0, t1


def _padded(bound: float | np.floating) -> float:
    """``bound`` widened by the relative round-off margin :data:`BOUND_MARGIN`."""
    return float(bound) * (1.0 + BOUND_MARGIN)


def _array(value: object, name: str, owner: str, *, ndim: int = 1) -> np.ndarray:
    """``value`` as a finite float array of at most ``ndim`` dimensions (a fresh copy)."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TrajectoryError(f"{owner}: parameter '{name}' must be numeric, got {value!r}") from exc
    if arr.ndim > ndim:
        kind = "a scalar or a 1-D array" if ndim == 1 else f"at most {ndim}-D"
        raise TrajectoryError(f"{owner}: parameter '{name}' must be {kind}, got shape {arr.shape}")
    if arr.size == 0:
        raise TrajectoryError(f"{owner}: parameter '{name}' is empty")
    bad = np.flatnonzero(~np.isfinite(arr))
    if bad.size:
        raise TrajectoryError(f"{owner}: parameter '{name}' contains NaN or inf at index {bad.tolist()}: {arr!r}")
    return arr


def _scalar(value: object, name: str, owner: str) -> float:
    """``value`` as a finite Python float."""
    arr = _array(value, name, owner, ndim=0)
    return float(arr)


def _vectors(owner: str, **params: object) -> dict[str, np.ndarray]:
    """Validate ``params`` and broadcast them to one common shape ``(n,)``.

    Returns read-only fresh float arrays, keyed like ``params``.
    """
    arrays = {name: np.atleast_1d(_array(v, name, owner)) for name, v in params.items()}
    try:
        shape = np.broadcast_shapes(*(a.shape for a in arrays.values()))
    except ValueError as exc:
        shapes = ", ".join(f"{k} {a.shape}" for k, a in arrays.items())
        raise TrajectoryError(
            f"{owner}: parameters have incompatible lengths ({shapes}); "
            "give each one value per joint or a single scalar"
        ) from exc
    out = {}
    for name, a in arrays.items():
        b = np.array(np.broadcast_to(a, shape))
        b.setflags(write=False)
        out[name] = b
    return out
