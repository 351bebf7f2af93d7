"""Base parameters: the combinations of the standard parameters π that the torque depends on.

Many columns of Y are zero or linear combinations of others for every motion (a body's
parameters that its joints never feel, the first joint's I_zz and rotor inertia, …), so only r
combinations β = K π ``(r,)`` can be identified. They are found once per model, on Y of
:data:`SAMPLES` seeded random states (q inside the limits, q̇ and q̈ standard normal), by
column-pivoted QR (``scipy.linalg.qr(pivoting=True)``) of Y with unit-norm columns:

    Y D⁻¹ Π = Q [R₁₁ R₁₂; 0 R₂₂],    rank r = #{i : |R_ii| > :data:`RANK_TOLERANCE` |R₁₁[0, 0]|}

The r pivoted columns B are independent; each remaining column d is Y_d = Y_B k_d with
k_d = R₁₁⁻¹ R₁₂ (rescaled by D), so Y π = Y_B (π_B + K_D π_D) for every π: β = π_B + K_D π_D,
i.e. K = [I K_D] in the pivoted order. β depends on the model's structure only, not on the
motion; whether a log excites all r of them is the conditioning of its own Y_B
(:func:`armtrack.identify.estimate.check_excitation`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from armtrack.identify.regressor import Regressor

#: random states used to find the structure of Y
SAMPLES = 200
#: relative size of R's diagonal below which a pivoted column is dependent
RANK_TOLERANCE = 1e-9
#: |coefficient| below which a combination's term is dropped from the text (and from K)
ZERO = 1e-10


@dataclass(frozen=True, eq=False)
class BaseParameters:
    """β = K π (see the module).

    Attributes:
        names: the p standard parameters' names.
        independent: the r columns of π kept as base columns, in pivot order ``(r,)``.
        K: ``(r, p)``, β = K π; K[:, independent] = I.
        rank: r.
        tolerance: the relative rank tolerance used.
    """

    names: tuple[str, ...]
    independent: np.ndarray
    K: np.ndarray
    rank: int
    tolerance: float

    def values(self, pi: np.ndarray) -> np.ndarray:
        """β = K π ``(r,)`` of standard parameters ``pi`` ``(p,)``."""
        return self.K @ pi

    def combination(self, i: int) -> str:
        """β_i as text, e.g. ``"link2.Izz + 0.25 link2.m + joint2.armature"``."""
        row = self.K[i]
        lead = int(self.independent[i])
        terms = [self.names[lead]]
        for k in np.flatnonzero(np.abs(row) > ZERO):
            if k == lead:
                continue
            c = row[k]
            sign = "−" if c < 0 else "+"
            mag = abs(c)
            coef = "" if abs(mag - 1.0) < 1e-9 else f"{mag:.6g} "
            terms.append(f"{sign} {coef}{self.names[k]}")
        return " ".join(terms)

    def label(self, i: int) -> str:
        """β_i's leading standard parameter (its pivot column), e.g. ``"link2.Izz"``."""
        return self.names[int(self.independent[i])]

    def null_space(self, scale: np.ndarray | None = None) -> np.ndarray:
        """An orthonormal basis ``(p, p − r)`` of the directions δ with K diag(scale) δ = 0: the
        changes of π (in units of ``scale``) that no torque measurement can see."""
        A = self.K if scale is None else self.K * scale
        vt = np.linalg.svd(A)[2]
        return vt[self.rank :].T


def base_parameters(regressor: Regressor, *, samples: int = SAMPLES, seed: int = 0,
                    tolerance: float = RANK_TOLERANCE) -> BaseParameters:  # fmt: skip
    """The base parameters of ``regressor``'s model (see the module)."""
    Y = regressor.matrix(*regressor.random_samples(samples, seed))
    norms = np.linalg.norm(Y, axis=0)
    live = norms > ZERO * max(float(norms.max()), 1e-300)
    scale = np.where(live, norms, 1.0)
    _, R, perm = scipy.linalg.qr(Y / scale, mode="economic", pivoting=True)
    diag = np.abs(np.diag(R))
    rank = int(np.count_nonzero(diag > tolerance * diag[0]))
    ind, dep = perm[:rank], perm[rank:]
    K = np.zeros((rank, Y.shape[1]))
    K[np.arange(rank), ind] = 1.0
    if dep.size:
        k_scaled = scipy.linalg.solve_triangular(R[:rank, :rank], R[:rank, rank:])
        k = k_scaled * scale[dep][None, :] / scale[ind][:, None]
        k[np.abs(k) < ZERO] = 0.0
        K[:, dep] = k
    return BaseParameters(regressor.names, ind, K, rank, tolerance)


__all__ = ["BaseParameters", "base_parameters"]
