"""The Coulomb law's velocity scale v_s, lead T and shape σ, chosen per joint from the log.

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

Then the law's other two choices, joint by joint in the same way (:func:`choose_friction_law`):

* the lead T among :data:`~armtrack.identify.regressor.FRICTION_LEADS` (σ((q̇ + T q̈) / v_s): the
  friction reverses T before the velocity; a MuJoCo ``frictionloss``, whose force is computed
  from the acceleration the other forces would give, leads by about timeconst / 2);
* the shape: σ = tanh, or the ramp clip(·, −1, 1) with a half-width v_s within three steps of
  the candidates' grid of the tanh's (a soft constraint's force is a linear ramp that saturates
  at f_c, which tanh, reaching f_c only slowly, does not follow);
* T once more, :data:`LEAD_STEPS` about the first choice (to 1.25 ms), for the chosen shape;
* v_s once more, two grid steps either side, for the chosen shape and T.

Each choice is kept only where it lowers S; with the plain law's data every joint keeps T = 0 and
tanh.

Each score is one OLS fit. Only joint j's friction column changes when its law does, and it is
non-zero only on joint j's rows, so the fits share the normal equations G = AᵀA of the
unit-column base regressor A on the fitted rows, updated in one row and column per trial, and S
comes from each joint's Gram matrix over all its rows, H_j = A_jᵀA_j, h_j = A_jᵀτ_j, t_j = τ_jᵀτ_j:
‖τ_j − A_j β‖² = t_j − 2 h_jᵀβ + βᵀH_jβ (so a trial costs r × r work, not a pass over the log;
the reported score is recomputed from the residual itself).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import scipy.linalg

#: the largest number of joint-by-joint sweeps
SWEEPS = 4
#: the steps (s) about each joint's first lead tried once its shape is chosen
LEAD_STEPS = (-0.005, -0.0025, -0.00125, 0.00125, 0.0025, 0.005)


class _NormalEquations:
    """OLS on the unit-column base regressor A = Y_B D⁻¹ ``(M, r)``, with columns replaceable."""

    def __init__(self, Yb: np.ndarray, tau: np.ndarray, keep: np.ndarray, nv: int):
        norms = np.linalg.norm(Yb, axis=0)
        self.d = np.where(norms > 0, norms, 1.0)
        A, self.tau, self.nv = Yb / self.d, tau, nv
        Ak = A[keep]
        self.G, self.b = Ak.T @ Ak, Ak.T @ tau[keep]
        scale = np.mean(tau.reshape(-1, nv) ** 2, axis=0)
        self.scale = np.maximum(scale, 1e-300)
        self.n = len(tau) // nv
        # each joint's rows, contiguous: A_j, τ_j and the fitted rows' mask as 0/1
        self.Aj = [np.ascontiguousarray(A[j::nv]) for j in range(nv)]
        self.tj = [np.ascontiguousarray(tau[j::nv]) for j in range(nv)]
        self.kj = [keep[j::nv].astype(float) for j in range(nv)]
        self.H = np.stack([Aj.T @ Aj for Aj in self.Aj])
        self.h = np.stack([Aj.T @ tj for Aj, tj in zip(self.Aj, self.tj, strict=True)])
        self.t = np.array([tj @ tj for tj in self.tj])

    def replace(self, col: int, joint: int, values: np.ndarray) -> None:
        """Column ``col`` of Y_B becomes ``values`` ``(N,)`` on joint ``joint``'s rows; the column
        must already be zero on the other joints' rows (as a joint's friction column is)."""
        Aj, tj = self.Aj[joint], self.tj[joint]
        x = values / self.d[col]
        Aj[:, col] = x
        xk = x * self.kj[joint]
        g = Aj.T @ xk
        self.G[:, col] = g
        self.G[col, :] = g
        self.b[col] = float(xk @ tj)
        g_all = Aj.T @ x
        self.H[joint, :, col] = g_all
        self.H[joint, col, :] = g_all
        self.h[joint, col] = float(x @ tj)

    def beta(self) -> np.ndarray:
        """The OLS fit of the current columns ``(r,)`` (unit-column scale)."""
        return scipy.linalg.cho_solve(scipy.linalg.cho_factor(self.G), self.b)

    def score(self) -> float:
        """S (see the module) of the current columns, from the Gram matrices."""
        beta = self.beta()
        squares = self.t - 2.0 * self.h @ beta + np.einsum("i,jik,k->j", beta, self.H, beta)
        return float(np.sum(np.maximum(squares, 0.0) / self.n / self.scale))

    def exact_score(self) -> float:
        """S of the current columns from the residual over all rows (what is reported)."""
        beta = self.beta()
        r = np.column_stack([tj - Aj @ beta for Aj, tj in zip(self.Aj, self.tj, strict=True)])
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
              "score": eq.exact_score(), "chosen": list(chosen)}  # fmt: skip
    return tuple(float(x) for x in chosen), record


def choose_friction_law(
    Yb: np.ndarray,
    tau: np.ndarray,
    keep: np.ndarray,
    columns: Sequence[int | None],
    coulomb: dict[float, np.ndarray],
    candidates: Sequence[float],
    leads: Sequence[float],
    law_columns: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict]:
    """v_s ``(nv,)`` (rad/s), T ``(nv,)`` (s), the ramp mask ``(nv,)`` and the search's record
    (see the module; the arguments as :func:`choose_velocity_scales`'s, with ``leads`` the T to
    compare and ``law_columns(v_s, T, ramp)`` the friction columns ``(N, nv)`` of any law)."""
    first, record = choose_velocity_scales(Yb, tau, keep, columns, coulomb, candidates)
    nv = len(columns)
    law = (np.array(first), np.zeros(nv), np.zeros(nv, dtype=bool))
    search = _Descent(_NormalEquations(Yb.copy(), tau, keep, nv), columns, law, law_columns)
    steps = {"velocity_scale": record["score"]}
    search.run([(law[0], np.full(nv, float(T)), law[2]) for T in leads])
    steps["lead"] = search.best
    grid = np.asarray(candidates)
    search.run(_widths(grid, search.law, range(-3, 4), np.ones(nv, dtype=bool)))
    steps["shape"] = search.best
    search.run([(search.law[0], search.law[1] + dT, search.law[2]) for dT in LEAD_STEPS])
    steps["lead_again"] = search.best
    search.run(_widths(grid, search.law, (-2, -1, 1, 2), search.law[2]))
    steps["velocity_scale_again"] = search.best
    v_s, lead, ramp = search.law
    record.update(leads=list(leads), scores_after=steps, score=search.eq.exact_score(), velocity_scale=v_s.tolist(),
                  lead=lead.tolist(), shape=["ramp" if r else "tanh" for r in ramp])  # fmt: skip
    return v_s, lead, ramp, record


def _widths(grid: np.ndarray, law, steps, ramp: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Options: each joint's v_s moved by ``steps`` along the candidates' grid (kept inside it),
    with the law's T and the shape mask ``ramp``."""
    index = np.array([int(np.argmin(np.abs(grid - x))) for x in law[0]])
    return [(grid[np.clip(index + k, 0, len(grid) - 1)], law[1], ramp) for k in steps]


class _Descent:
    """Joint-by-joint choice among whole-law options: ``law`` = (v_s, T, ramp) ``(nv,)`` each, the
    current choice, and ``law_columns`` its friction columns ``(N, nv)``; :meth:`run` compares, for
    each joint, its current law with each option's entry for that joint, and keeps the one of
    least S."""

    def __init__(self, eq: _NormalEquations, columns, law, law_columns):
        self.eq, self.columns, self.law_columns = eq, columns, law_columns
        self.law = tuple(np.array(x) for x in law)
        self.current = law_columns(*self.law)
        for j in range(eq.nv):
            self._assign(j, self.current[:, j])
        self.best = eq.score()

    def _assign(self, joint: int, values: np.ndarray) -> None:
        col = self.columns[joint]
        if col is not None:
            self.eq.replace(col, joint, values)

    def run(self, options: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> None:
        """Coordinate descent over the joints, at most :data:`SWEEPS` sweeps, among ``options``."""
        arrays = [self.law_columns(*option) for option in options]
        for _ in range(SWEEPS):
            changed = False
            for j in (j for j in range(self.eq.nv) if self.columns[j] is not None):
                trials = []
                for array in arrays:
                    self._assign(j, array[:, j])
                    trials.append(self.eq.score())
                k = int(np.argmin(trials))
                if trials[k] < self.best * (1 - 1e-12):
                    self.best, changed = trials[k], True
                    self.current[:, j] = arrays[k][:, j]
                    for part, value in zip(self.law, options[k], strict=True):
                        part[j] = value[j]
                self._assign(j, self.current[:, j])
            if not changed:
                break


__all__ = ["LEAD_STEPS", "SWEEPS", "choose_friction_law", "choose_velocity_scales"]
