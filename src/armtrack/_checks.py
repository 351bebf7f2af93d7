"""Validation at the boundary: arrays are normalised and checked once, with ``raise``."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from armtrack.errors import NonFiniteError, ShapeError


def vector(x: object, size: int, name: str, *, labels: Sequence[str] | None = None) -> np.ndarray:
    """Return ``x`` as a fresh finite float vector of shape ``(size,)``.

    A scalar is *not* broadcast: a wrong length is an error, so that a 7-vector given to a
    2-joint robot is reported instead of silently truncated.

    Raises:
        ShapeError: ``x`` does not have shape ``(size,)``.
        NonFiniteError: ``x`` contains NaN or inf (the message names the entries).
    """
    try:
        arr = np.array(x, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a numeric array of shape ({size},); got {x!r}") from exc
    if arr.shape != (size,):
        raise ShapeError(
            f"{name} must have shape ({size},), got shape {arr.shape}; "
            f"pass one value per {'coordinate' if labels is None else 'joint'}"
        )
    finite(arr, name, labels=labels)
    return arr


def finite(arr: np.ndarray, name: str, *, labels: Sequence[str] | None = None) -> None:
    """Raise :class:`NonFiniteError` if ``arr`` holds NaN or inf, naming the bad entries."""
    bad = ~np.isfinite(arr)
    if bad.any():
        idx = [int(i) for i in np.flatnonzero(bad)]
        where = [labels[i] for i in idx] if labels is not None and arr.ndim == 1 else idx
        raise NonFiniteError(
            f"{name} contains NaN or inf at {where}: {arr!r}; "
            "check the values you passed (a diverged simulation or an uninitialised array?)"
        )


def scalar(x: object, name: str) -> float:
    """Return ``x`` as a finite float; an array, a string or NaN/inf is refused.

    Raises:
        ShapeError: ``x`` is not a single real number.
        NonFiniteError: ``x`` is NaN or inf.
    """
    if isinstance(x, (str, bytes)) or np.ndim(x) != 0:
        raise ShapeError(f"{name} must be a single number, got {x!r}")
    try:
        value = float(x)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise ShapeError(f"{name} must be a single number, got {x!r}") from exc
    if not np.isfinite(value):
        raise NonFiniteError(f"{name} must be finite, got {value}")
    return value
