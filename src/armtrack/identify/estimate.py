"""Least-squares estimates of the base parameters, their standard errors, and the check that a
motion excites them all.

With the base regressor Y_B ``(M, r)`` and the stacked torques τ ``(M,)`` (M rows, each one
joint's equation at one sample; ``joints`` ``(M,)`` says which joint):

* ordinary least squares (OLS): β̂ = argmin ‖Y_B β − τ‖²;
* weighted (WLS): each joint's rows divided by its noise level σ_j, the RMS of the joint's OLS
  residual (Gautier's weighting; σ_j² = ‖r_j‖² / (N_j − r / nv)), so that a joint with large
  torques does not drown the others: β̂ = argmin ‖W (Y_B β − τ)‖², W = diag(1/σ_j);
* standard errors from the residual covariance: Cov(β̂) = s² (Y_Bᵀ W² Y_B)⁻¹ with
  s² = ‖W r‖² / (N nv − r), σ(β̂_i) = √Cov_ii.

The excitation check refuses a motion whose (weighted, unit-column) Y_B has a condition number
above :data:`MAX_CONDITION`: some base parameter is then not determined by the log, and the
message names it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armtrack.errors import ConditionError
from armtrack.identify.base import BaseParameters

#: the largest condition number of the unit-column base regressor a log may have
MAX_CONDITION = 1e5


@dataclass(frozen=True, eq=False)
class LeastSquares:
    """A (weighted) least-squares fit of β.

    Attributes:
        beta: β̂ ``(r,)``.
        cov: Cov(β̂) ``(r, r)``.
        weights: 1/σ_j per joint ``(nv,)`` (ones for OLS).
        residual: τ − Y_B β̂ per row ``(M,)`` (N·m).
        joints: the joint of each row ``(M,)``.
    """

    beta: np.ndarray
    cov: np.ndarray
    weights: np.ndarray
    residual: np.ndarray
    joints: np.ndarray

    def residual_rms(self, nv: int) -> np.ndarray:
        """RMS of the residual per joint ``(nv,)`` (N·m)."""
        return np.array([np.sqrt(np.mean(self.residual[self.joints == j] ** 2)) for j in range(nv)])

    @property
    def sigma(self) -> np.ndarray:
        """σ(β̂_i) ``(r,)``."""
        return np.sqrt(np.maximum(np.diag(self.cov), 0.0))


def least_squares(
    Yb: np.ndarray, tau: np.ndarray, joints: np.ndarray, nv: int, weights: np.ndarray | None = None
) -> LeastSquares:
    """β̂ and its covariance for rows weighted by their joint (``weights`` ``(nv,)``, default ones)."""
    w = np.ones(nv) if weights is None else np.asarray(weights, dtype=float)
    row_w = w[joints]
    A, y = Yb * row_w[:, None], tau * row_w
    Q, R = np.linalg.qr(A)
    beta = np.linalg.solve(R, Q.T @ y)
    r = y - A @ beta
    dof = max(len(y) - Yb.shape[1], 1)
    s2 = float(r @ r) / dof
    R_inv = np.linalg.inv(R)
    cov = s2 * (R_inv @ R_inv.T)
    return LeastSquares(beta, cov, w, tau - Yb @ beta, joints)


def joint_weights(fit: LeastSquares, nv: int, rank: int) -> np.ndarray:
    """1/σ_j from the residuals of a first fit, σ_j² = ‖r_j‖² / (N_j − r/nv)."""
    sigma = np.array(
        [np.sqrt(np.sum(fit.residual[fit.joints == j] ** 2) / max(np.sum(fit.joints == j) - rank / nv, 1.0))
         for j in range(nv)]
    )  # fmt: skip
    floor = 1e-9 * max(float(sigma.max()), 1e-300)
    return 1.0 / np.maximum(sigma, floor)


def condition(Yb: np.ndarray) -> float:
    """κ of ``Yb`` with unit-norm columns (does not depend on the parameters' units)."""
    norms = np.linalg.norm(Yb, axis=0)
    s = np.linalg.svd(Yb / np.where(norms > 0, norms, 1.0), compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


def check_excitation(Yb: np.ndarray, base: BaseParameters, where: str) -> float:
    """κ of the log's unit-column Y_B; refuse it above :data:`MAX_CONDITION` (or a zero column).

    Raises:
        ConditionError: naming the base parameter the motion determines worst and how to fix it.
    """
    norms = np.linalg.norm(Yb, axis=0)
    if np.any(norms <= 1e-12 * max(float(norms.max()), 1e-300)):
        i = int(np.argmin(norms))
        raise ConditionError(
            f"{where}: the motion does not excite {base.combination(i)} at all (its regressor column is zero: a "
            "joint that never moves, or never accelerates); excite every joint, e.g. with armtrack excite, or "
            "identify fewer terms (--no-armature, --no-friction)"
        )
    Yn = Yb / norms
    _, s, vt = np.linalg.svd(Yn, full_matrices=False)
    kappa = float(s[0] / s[-1]) if s[-1] > 0 else float("inf")
    if kappa > MAX_CONDITION:
        worst = np.argsort(-np.abs(vt[-1]))[:3]
        names = ", ".join(base.label(int(i)) for i in worst)
        raise ConditionError(
            f"{where}: the motion does not excite every base parameter: the base regressor's condition number is "
            f"{kappa:.3g} > {MAX_CONDITION:.0e} (rank-deficient motion); the weakest direction mixes {names}. Move "
            "every joint through a rich motion (armtrack excite designs one), or join several logs"
        )
    return kappa


__all__ = ["MAX_CONDITION", "LeastSquares", "check_excitation", "condition", "joint_weights", "least_squares"]
