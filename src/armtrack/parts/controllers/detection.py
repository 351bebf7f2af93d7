"""Collision detection on a disturbance observer's residual with a noise model: the residual's
covariance Σ in normal tracking and the whitened statistic rᵀ Σ⁻¹ r (docs/derivations.md,
section 5.1, "Collision detection"). The residual's noise under quantised positions is about M̂
times that of an acceleration estimate, correlated across joints; whitened, a push on a heavy
joint also counts through the light joints it moves.
"""

from __future__ import annotations

import numpy as np

from armtrack.errors import ConfigError


def checked_covariance(value: object, nv: int, where: str) -> tuple[np.ndarray | None, tuple | None]:
    """Σ ``(nv, nv)`` checked symmetric positive definite, and (Σ⁻¹, diag Σ⁻¹); (None, None) for None."""
    if value is None:
        return None, None
    S = np.asarray(value, dtype=float)
    if S.shape != (nv, nv) or not np.all(np.isfinite(S)):
        raise ConfigError(f"{where}: noise_covariance must be a finite ({nv}, {nv}) matrix, got shape {S.shape}")
    if not np.allclose(S, S.T, rtol=1e-9, atol=0.0) or np.linalg.eigvalsh(0.5 * (S + S.T)).min() <= 0.0:
        raise ConfigError(
            f"{where}: noise_covariance must be symmetric positive definite; estimate it from a run of normal "
            "tracking with noise_covariance(result)"
        )
    inv = np.linalg.inv(S)
    return S, (inv, np.diag(inv).copy())


def noise_covariance(result, after: float = 0.0) -> np.ndarray:
    """Σ ``(nv, nv)`` ((N·m)²): the covariance of the residual r₁ (``result.extra["tau_d_hat"]``)
    over the samples at t ≥ ``after`` (s) of a run of normal tracking, for whitened detection.

    Raises:
        ConfigError: a result without the residual's series, or fewer than nv + 1 samples.
    """
    r = result.extra.get("tau_d_hat") if hasattr(result, "extra") else None
    if r is None:
        raise ConfigError("noise_covariance: the result has no disturbance-observer residual (extra['tau_d_hat'])")
    r = np.asarray(r)[np.asarray(result.t) >= after]
    if len(r) <= r.shape[1]:
        raise ConfigError(f"noise_covariance: {len(r)} samples after t = {after:g} s; need more than {r.shape[1]}")
    return np.cov(r.T)


__all__ = ["checked_covariance", "noise_covariance"]
