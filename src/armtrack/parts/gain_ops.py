"""x ↦ K x for gains, one run or N runs at once: elementwise for diagonal gains (the same
numbers as ``K @ x``, cheaper for small n), a matrix product otherwise."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from armtrack.gains import Gain


def gain_product(gain: Gain) -> Callable[[np.ndarray], np.ndarray]:
    """x ↦ K x ``(nv,)``: elementwise for a diagonal K, ``ndarray.dot`` otherwise."""
    if gain.is_diagonal:
        return np.diag(gain.matrix).copy().__mul__
    return gain.matrix.dot


class GainBatch:
    """x ↦ K_i x_i for each run i, x ``(N, nv)``: elementwise for diagonal gains, a batched
    matrix–vector product otherwise. ``keep(mask)`` drops runs."""

    def __init__(self, gains: Sequence[Gain]) -> None:
        distinct = {id(g): g for g in gains}  # runs often share one Gain object
        self.full = not all(g.is_diagonal for g in distinct.values())
        rows = {i: (g.matrix if self.full else g.diagonal) for i, g in distinct.items()}
        if len(rows) == 1:
            k = next(iter(rows.values()))
            self.k = np.broadcast_to(k, (len(gains), *k.shape))  # (N, nv) or (N, nv, nv), read-only
        else:
            self.k = np.array([rows[id(g)] for g in gains])

    def __call__(self, x: np.ndarray) -> np.ndarray:
        if self.full:
            return np.einsum("nij,nj->ni", self.k, x)
        return self.k * x

    def keep(self, mask: np.ndarray) -> None:
        self.k = self.k[mask]
