"""The Coulomb law's velocity scale v_s, chosen per joint from the log.

The smooth law f_c,j tanh(q̇_j / v_s,j) stands for a joint's dry friction, whose true rise from
−f_c to +f_c around q̇ = 0 is a property of that joint (of its gearbox on a real arm; on a MuJoCo
arm of the ``frictionloss`` soft constraint, whose force rises over a band of about
f_c (1 − d) / (d b_ref M_jj) rad/s: d the constraint's impedance, b_ref = 2 / timeconst, M_jj the
joint's inertia, so a light wrist joint's band is ten times a shoulder's). One v_s for all joints
cannot fit them all, so v_s is chosen per joint, by coordinate descent on the score

    S(v_s) = Σ_j RMS_t(r_j)² / RMS_t(τ_j)²,    r = τ − Y_B(v_s) β̂_OLS(v_s)

over the candidates :data:`~armtrack.identify.regressor.FRICTION_VELOCITIES`: first the best
common v_s, then, joint by joint, the candidate that lowers S most with the others held, until
a sweep changes nothing (at most :data:`SWEEPS`). β̂ is fitted on the rows the fit uses; S is
taken over *all* rows, the slow ones included: v_s shapes the law near rest, which is where the
rows left out of the fit are.

Each score is one OLS fit. Only joint j's friction column changes when v_s,j does, and it is
non-zero only on joint j's rows, so the fits share the normal equations G = AᵀA of the
unit-column base regressor A, updated in one row and column per trial (a few hundred trials
cost about as much as one fit of the whole log).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.linalg

#: the largest number of joint-by-joint sweeps
SWEEPS = 4


class _NormalEquations:
    """OLS on the unit-column base regressor A = Y_B D⁻¹ ``(M, r)``, with columns replaceable."""

    def __init__(self, Yb: np.ndarray, tau: np.ndarray, keep: np.ndarray, nv: int):
        norms = np.linalg.norm(Yb, axis=0)
        self.d = np.where(norms > 0, norms, 1.0)
        self.A, self.tau, self.keep, self.nv = Yb / self.d, tau, keep, nv
        Ak = self.A[keep]
        self.G, self.b = Ak.T @ Ak, Ak.T @ tau[keep]
        scale = np.mean(tau.reshape(-1, nv) ** 2, axis=0)
        self.scale = np.maximum(scale, 1e-300)

    def replace(self, col: int, joint: int, values: np.ndarray) -> None:
        """Column ``col`` of Y_B becomes ``values`` ``(N,)`` on joint ``joint``'s rows; the column
        must already be zero on the other joints' rows (as a joint's friction column is)."""
        nv = self.nv
        rows = slice(joint, None, nv)
        x = values / self.d[col]
        self.A[rows, col] = x
        k = self.keep[rows]
        Ak = self.A[rows][k]
        g = Ak.T @ x[k]
        self.G[:, col] = g
        self.G[col, :] = g
        self.b[col] = float(x[k] @ self.tau[rows][k])

    def score(self) -> float:
        """S (see the module) of the current columns."""
        beta = scipy.linalg.cho_solve(scipy.linalg.cho_factor(self.G), self.b)
        r = (self.tau - self.A @ beta).reshape(-1, self.nv)
        return float(np.sum(np.mean(r**2, axis=0) / self.scale))


def choose_velocity_scales(
    Yb: np.ndarray,
    tau: np.ndarray,
    keep: np.ndarray,
    columns: Sequence[int | None],
    coulomb: dict[float, np.ndarray],
    candidates: Sequence[float],
) -> tuple[tuple[float, ...], dict]:
    """v_s per joint ``(nv,)`` (rad/s) and the search's record (see the module).

    Args:
        Yb: the base regressor of all rows ``(N nv, r)``, sample-major.
        tau: the torques ``(N nv,)`` (N·m).
        keep: the rows the fit uses ``(N nv,)``.
        columns: for each joint, its friction column in Yb (None: not a base column; that joint
            keeps the common v_s).
        coulomb: candidate v_s → the friction columns ``(N, nv)`` of every joint.
        candidates: the v_s to compare.
    """
    nv = len(columns)
    eq = _NormalEquations(Yb.copy(), tau, keep, nv)

    def assign(joint: int, v_s: float) -> None:
        col = columns[joint]
        if col is not None:
            eq.replace(col, joint, coulomb[v_s][:, joint])

    common = []
    for v_s in candidates:
        for j in range(nv):
            assign(j, v_s)
        common.append(eq.score())
    start = candidates[int(np.argmin(common))]
    chosen = [start] * nv
    for j in range(nv):
        assign(j, start)
    best, sweeps = min(common), 0
    for sweeps in range(1, SWEEPS + 1):  # noqa: B007 - the count is reported
        changed = False
        for j in (j for j in range(nv) if columns[j] is not None):
            trials = []
            for v_s in candidates:
                assign(j, v_s)
                trials.append(eq.score())
            k = int(np.argmin(trials))
            if trials[k] < best * (1 - 1e-12):
                best, changed = trials[k], changed or candidates[k] != chosen[j]
                chosen[j] = candidates[k]
            assign(j, chosen[j])
        if not changed:
            break
    record = {"candidates": list(candidates), "common_scores": common, "common": start, "sweeps": sweeps,
              "score": best, "chosen": list(chosen)}  # fmt: skip
    return tuple(float(x) for x in chosen), record


__all__ = ["SWEEPS", "choose_velocity_scales"]
