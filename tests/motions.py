"""Motions the identification tests share (a helper module, not a test file)."""

from __future__ import annotations

import numpy as np

from armtrack.trajectories import FourierSeries


def random_fourier_at_rest(
    seed: int, offset: list[float], base_frequency: float, periods: int, *, scale: float = 0.3, decaying: bool = False
) -> FourierSeries:
    """A random four-harmonic Fourier series per joint of a two-joint arm that starts at rest.

    Coefficients a, b ``(2, 4)`` (rad) are ``scale`` × standard normal draws (``a`` first),
    divided by the harmonic number l when ``decaying``; the last harmonic's are then set so that
    Σₗ l·a_l = 0 and Σₗ l²·b_l = 0 (q̇_d(0) = q̈_d(0) = 0, :class:`FourierSeries`' condition).
    ``offset`` (rad), ``base_frequency`` f₀ (Hz), ``periods`` the number of periods played.
    """
    rng = np.random.default_rng(seed)
    k = np.arange(1, 5)
    if decaying:
        a, b = scale * rng.standard_normal((2, 4)) / k, scale * rng.standard_normal((2, 4)) / k
    else:
        a, b = scale * rng.standard_normal((2, 4)), scale * rng.standard_normal((2, 4))
    a[:, -1] = -(a[:, :-1] @ k[:-1]) / k[-1]
    b[:, -1] = -(b[:, :-1] @ k[:-1] ** 2) / k[-1] ** 2
    return FourierSeries(np.array(offset), a, b, base_frequency, periods=periods)
