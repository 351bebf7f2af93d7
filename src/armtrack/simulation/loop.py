"""The sampled closed loop: the periods of :class:`~armtrack.simulation.period.Period`, one after
the other, with recording and a divergence check after each.

Single runs (:func:`armtrack.simulate`) give :func:`run` a period on the parts' per-run forms
(configurations ``(nq,)``); batches (:func:`armtrack.simulation.simulate_batch`) one on their
batch forms (joint coordinates ``(N, nv)``), with a monitor that drops diverged runs
(``keep``). The period itself is not spelled here: :func:`run` calls its two halves,
``measure`` (y, q̂̇, τ at tₖ) and ``advance`` (the observer's rule and the plant's step), and
records in between.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

import numpy as np

from armtrack.reference import Reference
from armtrack.simulation.period import Period

Monitor = Callable[[float, np.ndarray, np.ndarray, np.ndarray, Any], "np.ndarray | None"]
Recorder = Callable[[int, float, np.ndarray, np.ndarray, Any, np.ndarray, np.ndarray], None]

__all__ = ["Monitor", "Period", "Recorder", "run"]


def run(
    period: Period,
    refs: Iterable[Reference],
    q: np.ndarray,
    v: np.ndarray,
    h: float,
    n_steps: int,
    every: int,
    record: Recorder,
    monitor: Monitor,
    *,
    report: Callable[[float], None] | None = None,
) -> None:
    """Run periods 0 … n_steps − 1 from (q, q̇), recording samples 0, every, 2 every, … n_steps.

    Args:
        period: the parts' period (per-run or batch forms).
        refs: the references at t₀, t₁, … t_{n_steps}, iterated once (a lazy iterable keeps
            memory flat and creates no long-lived objects); a batch's has ``keep(mask)``.
        q, v: initial state (configuration and velocity, or θ and q̇ ``(N, nv)`` for a batch).
        h: the period (s).
        record: ``record(row, t, q, v, observer, v_hat, tau)`` at the recorded samples.
        monitor: ``monitor(t, q, v, dx, observer)`` after each period (dx: the plant's tangent
            displacement over it, which a monitor sums into unwrapped coordinates when it needs
            them): raises, returns None (all runs fine) or a mask of the runs to keep (a batch
            drops the others; a batch also chooses its thread count there).
        report: progress callback taking the fraction done.
    """
    measure, advance, obs = period.measure, period.advance, period.observer
    row, next_row = 0, 0
    upcoming = iter(refs)
    ref = next(upcoming)
    for k in range(n_steps):
        t = k * h
        y, v_hat, tau = measure(t, q, v, ref)
        if k == next_row:
            record(row, t, q, v, obs, v_hat, tau)
            row += 1
            next_row += every
        ref_next = next(upcoming)
        q, v, dx = advance(t, q, v, y, ref, tau, ref_next, v_hat)
        ref = ref_next
        keep = monitor(t + h, q, v, dx, obs)
        if keep is not None:
            if not keep.any():
                return
            q, v, ref = _drop(period, refs, keep, q, v, ref)
        if report and k % 100 == 0:
            report(k / n_steps)
    t = n_steps * h  # the last sample: measured and recorded, no period after it
    _y, v_hat, tau = measure(t, q, v, ref)
    if n_steps == next_row:
        record(row, t, q, v, obs, v_hat, tau)


def _drop(
    period: Period, refs: Any, keep: np.ndarray, q: np.ndarray, v: np.ndarray, ref_next: Reference
) -> tuple[np.ndarray, np.ndarray, Reference]:
    """A batch without the runs where ``keep`` ``(N,)`` is False: parts, state, references."""
    period.keep(keep)
    refs.keep(keep)  # only batches drop runs
    return q[keep], v[keep], Reference(*(r if r.ndim == 1 else r[keep] for r in ref_next))
