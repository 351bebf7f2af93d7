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
import scipy.linalg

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


def triangular_factor(A: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R ``(r, r)`` and z = Qᵀ y of the thin QR factorisation A = Q R of a tall A ``(M, r)``, by
    CholeskyQR2 on unit-norm columns: G = AᵀA = R₁ᵀR₁, Q₁ = A R₁⁻¹, then once more on Q₁ (the
    second pass restores orthogonality to round-off for κ(A) up to about 1e7). Only r × r
    factorisations and matrix products: a Householder QR of a tall matrix on a busy machine spends
    most of its time waiting on BLAS threads, these products do not."""
    norms = np.linalg.norm(A, axis=0)
    d = np.where(norms > 0, norms, 1.0)
    As = A / d
    R1 = scipy.linalg.cholesky(As.T @ As)
    Q1 = scipy.linalg.solve_triangular(R1, As.T, trans="T").T
    R = scipy.linalg.cholesky(Q1.T @ Q1) @ R1 * d  # the columns of R scaled back: A = As D
    z = scipy.linalg.solve_triangular(R, A.T @ y, trans="T")
    return R, z


def least_squares(
    Yb: np.ndarray, tau: np.ndarray, joints: np.ndarray, nv: int, weights: np.ndarray | None = None
) -> LeastSquares:
    """β̂ and its covariance for rows weighted by their joint (``weights`` ``(nv,)``, default ones)."""
    w = np.ones(nv) if weights is None else np.asarray(weights, dtype=float)
    row_w = w[joints]
    A, y = Yb * row_w[:, None], tau * row_w
    R, z = triangular_factor(A, y)
    beta = scipy.linalg.solve_triangular(R, z)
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
    """κ of ``Yb`` with unit-norm columns (does not depend on the parameters' units), from the
    eigenvalues of its r × r Gram matrix."""
    norms = np.linalg.norm(Yb, axis=0)
    Yn = Yb / np.where(norms > 0, norms, 1.0)
    eig = np.linalg.eigvalsh(Yn.T @ Yn)
    return float(np.sqrt(eig[-1] / eig[0])) if eig[0] > 0 else float("inf")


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
    eig, vec = np.linalg.eigh(Yn.T @ Yn)  # κ² of Y_B: the Gram matrix is r × r
    kappa = float(np.sqrt(eig[-1] / eig[0])) if eig[0] > 0 else float("inf")
    if kappa > MAX_CONDITION:
        worst = np.argsort(-np.abs(vec[:, 0]))[:3]
        names = ", ".join(base.label(int(i)) for i in worst)
        raise ConditionError(
            f"{where}: the motion does not excite every base parameter: the base regressor's condition number is "
            f"{kappa:.3g} > {MAX_CONDITION:.0e} (rank-deficient motion); the weakest direction mixes {names}. Move "
            "every joint through a rich motion (armtrack excite designs one), or join several logs"
        )
    return kappa


__all__ = ["MAX_CONDITION", "LeastSquares", "check_excitation", "condition", "joint_weights", "least_squares"]
