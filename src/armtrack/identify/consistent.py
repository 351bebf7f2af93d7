"""The physically consistent fit: the least-squares fit of the torque over parameters that are
rigid bodies, solved as a linear matrix inequality (LMI) with cvxpy and Clarabel.

A body's 10 parameters (m, h = m c, I about the frame's origin) are those of a mass
distribution with positive density exactly when its pseudo-inertia is positive semidefinite
(Wensing, Kim & Slotine, IEEE RA-L 2017):

    J(π_b) = [[Σ, h], [hᵀ, m]] ⪰ 0,    Σ = ½ tr(I) 𝟙 − I      (4 × 4)

which implies m ≥ 0, an inertia about the centre of mass that is positive semidefinite and
satisfies the triangle inequalities, and a centre of mass inside the body. The constraint is put
on what ``identified.urdf`` will hold, each moving link's own parameters π_b − F_b (F_b: the
links welded to it, as the URDF says; :mod:`armtrack.identify.urdf`), with a small margin:
J(π_b − F_b) ⪰ ε J(π_b⁰ − F_b), ε = :data:`MARGIN` (so no link becomes massless or flat);
damping, Coulomb friction and rotor inertia are ≥ 0.

The problem is solved in the scaled deviation δ = S⁻¹ (π − π⁰) from the nominal (URDF) model
π⁰, S the parameters' natural sizes (a body's nominal mass m, m ℓ and m ℓ² with ℓ its size; the
per-joint terms' torque RMS over their column's RMS), and on the *reduced* problem: with the
QR factor R ``(r, r)`` and z = Qᵀ W τ of the weighted base regressor W Y_B = Q R,
‖W (Y_B β − τ)‖² = ‖R β − z‖² + const., so the solver sees r residuals, whatever the log's length:

    minimise  ‖R K (π⁰ + S δ) − z‖² + λ ‖Nᵀ δ‖²    s.t. the LMIs and bounds above

(first tried with the fit held exactly, R K (π⁰ + S δ) = z, minimising ‖Nᵀ δ‖² alone: when the
least-squares β is the β of some rigid bodies, the consistent fit is then the least-squares
one, to the solver's accuracy on the constraints rather than on a flat objective)

N ``(p, p − r)`` spans the changes of π that no torque sees (K S N = 0). Their regulariser,
weight λ = :data:`REGULARISATION` ‖R K S‖², picks among the parameter sets that fit the data
equally well the one closest to the URDF (for the arm's first joint, how its fixed-axis inertia
splits between the link's I_zz and the rotor; how mass moves between links that only appear
summed, …): those directions are not identifiable, and the nominal model is the only
information there is about them. It never competes with the fit. When the unconstrained
minimiser (the least-squares β with the URDF's values in N) already satisfies every
constraint it *is* the solution, and no solver runs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from armtrack.errors import ArmtrackError, MissingDependencyError
from armtrack.identify.base import BaseParameters
from armtrack.identify.regressor import Regressor

#: J(π_b − F_b) ⪰ MARGIN · J(π_b⁰ − F_b): the least share of its nominal pseudo-inertia a link keeps
MARGIN = 1e-3
#: λ / ‖R K S‖₂² of the regulariser in the unidentifiable directions
REGULARISATION = 1e-6
#: the per-joint terms bounded below by 0
NONNEGATIVE_TERMS = ("damping", "friction", "armature")


class SolverError(ArmtrackError, RuntimeError):
    """The LMI solver did not reach an optimal solution."""


def pseudo_inertia(p10: np.ndarray) -> np.ndarray:
    """J ``(4, 4)`` of 10 parameters in Pinocchio's order (m, mx, my, mz, Ixx, Ixy, Iyy, Ixz, Iyz, Izz)."""
    m, hx, hy, hz, ixx, ixy, iyy, ixz, iyz, izz = np.asarray(p10, dtype=float)
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    J = np.zeros((4, 4))
    J[:3, :3] = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    J[:3, 3] = J[3, :3] = (hx, hy, hz)
    J[3, 3] = m
    return J


@dataclass(frozen=True)
class Consistency:
    """How far a parameter set is inside the consistent set.

    Attributes:
        ok: every link's J(π_b − F_b) − ε J⁰ ⪰ 0 and every bounded term ≥ 0 (to round-off).
        min_eigenvalue: per link, the smallest eigenvalue of J(π_b − F_b) (kg·m² … mixed units).
        masses: per link, its own mass (kg).
        solver: ``"none"`` (the least-squares solution was consistent) or the solver's name and status.
    """

    ok: bool
    min_eigenvalue: tuple[float, ...]
    masses: tuple[float, ...]
    solver: str = "none"


def from_pseudo_inertia(J: np.ndarray) -> np.ndarray:
    """The 10 parameters of a pseudo-inertia J ``(4, 4)``: m = J₄₄, h = J[:3, 3], I = tr(Σ) 𝟙 − Σ."""
    sigma = J[:3, :3]
    inertia = np.trace(sigma) * np.eye(3) - sigma
    return np.array([J[3, 3], *J[:3, 3], inertia[0, 0], inertia[0, 1], inertia[1, 1], inertia[0, 2],
                     inertia[1, 2], inertia[2, 2]])  # fmt: skip


def polish(regressor: Regressor, pi: np.ndarray, fixed: np.ndarray, margin: float = MARGIN) -> np.ndarray:
    """``pi`` with every link's own pseudo-inertia lifted to at least its floor, max(ε λ_min(J⁰),
    1e-9 λ_max(J⁰)), and the bounded terms to ≥ 0: it moves π only by the solver's round-off, so
    that what ``identified.urdf`` holds is strictly a rigid body (as the URDF loader checks)."""
    pi = np.array(pi, dtype=float)
    nominal = regressor.nominal[: regressor.n_inertial].reshape(regressor.nb, 10)
    for b in range(regressor.nb):
        sl = slice(10 * b, 10 * b + 10)
        eig0 = np.linalg.eigvalsh(pseudo_inertia(nominal[b] - fixed[b]))
        floor = max(margin * eig0[0], 1e-9 * max(eig0[-1], 1e-300))
        lam, V = np.linalg.eigh(pseudo_inertia(pi[sl] - fixed[b]))
        if lam[0] < floor:
            pi[sl] = from_pseudo_inertia((V * np.maximum(lam, floor)) @ V.T) + fixed[b]
    for term in NONNEGATIVE_TERMS:
        idx = regressor.term_columns(term)
        if idx is not None:
            pi[idx] = np.maximum(pi[idx], 0.0)
    return pi


def check_consistency(
    regressor: Regressor, pi: np.ndarray, fixed: np.ndarray, margin: float = MARGIN, tolerance: float = 1e-7
) -> Consistency:
    """Whether ``pi`` satisfies the constraints of the module (``fixed`` ``(nb, 10)``: F_b), to
    ``tolerance`` relative to the largest entry of each nominal J⁰."""
    own = pi[: regressor.n_inertial].reshape(regressor.nb, 10) - fixed
    own0 = regressor.nominal[: regressor.n_inertial].reshape(regressor.nb, 10) - fixed
    ok, eigs = True, []
    for b in range(regressor.nb):
        J, J0 = pseudo_inertia(own[b]), pseudo_inertia(own0[b])
        tol = tolerance * max(1e-12, float(np.abs(J0).max()))
        ok &= bool(np.linalg.eigvalsh(J - margin * J0).min() >= -tol)
        eigs.append(float(np.linalg.eigvalsh(J).min()))
    terms = regressor.split(pi)
    ok &= all(bool(np.all(terms[t] >= 0.0)) for t in NONNEGATIVE_TERMS)
    return Consistency(ok, tuple(eigs), tuple(float(m) for m in own[:, 0]))


def parameter_scale(regressor: Regressor, fixed: np.ndarray, Y: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """S ``(p,)``: per body (m, m ℓ ×3, m ℓ² ×6) from its nominal own link (ℓ its radius of gyration
    or centre-of-mass distance, at least 1 cm); per joint term, RMS(τ_j) / RMS(column)."""
    S = np.ones(regressor.p)
    nominal = regressor.nominal[: regressor.n_inertial].reshape(regressor.nb, 10)
    total_mass = max(float(nominal[:, 0].sum()), 1e-3)
    for b in range(regressor.nb):
        own = nominal[b] - fixed[b]
        m = own[0] if own[0] > 1e-6 * total_mass else max(nominal[b, 0], 1e-3 * total_mass)
        inertia = np.trace(pseudo_inertia(own)[:3, :3]) / max(m, 1e-300)
        ell = max(np.sqrt(max(inertia, 0.0)), np.linalg.norm(own[1:4]) / max(m, 1e-300), 0.01)
        S[10 * b : 10 * b + 10] = [m, *(3 * [m * ell]), *(6 * [m * ell**2])]
    rows = tau.reshape(-1, regressor.nv)
    cols = Y.reshape(rows.shape[0], regressor.nv, regressor.p)
    for k in range(regressor.n_inertial, regressor.p):
        j = (k - regressor.n_inertial) % regressor.nv
        rms_col = float(np.sqrt(np.mean(cols[:, j, k] ** 2)))
        S[k] = float(np.sqrt(np.mean(rows[:, j] ** 2))) / rms_col if rms_col > 0 else 1.0
    return S


def consistent_fit(
    regressor: Regressor,
    base: BaseParameters,
    R: np.ndarray,
    z: np.ndarray,
    fixed: np.ndarray,
    scale: np.ndarray,
    margin: float = MARGIN,
) -> tuple[np.ndarray, Consistency]:
    """π ``(p,)`` of the module's problem, and its :class:`Consistency`.

    Raises:
        MissingDependencyError: cvxpy or Clarabel is not installed (only when the solver is needed).
        SolverError: the solver failed.
    """
    pi0 = regressor.nominal
    A = R @ base.K * scale
    c = z - R @ base.K @ pi0
    delta = np.linalg.lstsq(A, c, rcond=None)[0]  # minimum norm: the URDF's values where Y sees nothing
    pi = pi0 + scale * delta
    report = check_consistency(regressor, pi, fixed, margin, tolerance=0.0)
    if report.ok:
        return pi, report
    delta, status = _solve(regressor, base, A, c, fixed, scale, margin)
    pi = polish(regressor, pi0 + scale * delta, fixed, margin)  # the solver's round-off below a bound
    report = check_consistency(regressor, pi, fixed, 0.99 * margin)
    return pi, Consistency(report.ok, report.min_eigenvalue, report.masses, status)


def _solve(regressor, base, A, c, fixed, scale, margin) -> tuple[np.ndarray, str]:
    """δ of the LMI problem: first with the least-squares fit kept exactly (A δ = c: only the
    unidentifiable directions move, ‖Nᵀδ‖² minimised), which keeps the estimate unbiased when the
    least-squares β is consistent with some rigid bodies; when it is not (noise, model error),
    the fit itself gives way (the module's problem)."""
    cp = _cvxpy()
    delta = cp.Variable(regressor.p)
    null = base.null_space(scale)
    norm = float(np.linalg.norm(A, 2))  # the objective divided by ‖A‖²: well scaled for the solver
    A, c = A / norm, c / norm
    regulariser = cp.sum_squares(null.T @ delta) if null.size else cp.Constant(0.0)
    constraints = _constraints(cp, regressor, delta, fixed, scale, margin)
    exact = cp.Problem(cp.Minimize(regulariser), [*constraints, A @ delta == c])
    status = _run(cp, exact)
    if status in ("optimal", "optimal_inaccurate") and delta.value is not None:
        return np.asarray(delta.value, dtype=float), f"clarabel, least squares kept ({status})"
    fit = cp.Problem(cp.Minimize(cp.sum_squares(A @ delta - c) + REGULARISATION * regulariser), constraints)
    status = _run(cp, fit)
    if status not in ("optimal", "optimal_inaccurate") or delta.value is None:
        raise SolverError(f"the consistent fit's LMI solver (Clarabel) ended with status '{status}'; try --method wls")
    return np.asarray(delta.value, dtype=float), f"clarabel, fit traded for consistency ({status})"


def _constraints(cp, regressor, delta, fixed, scale, margin) -> list:
    """J(π_b − F_b) − ε J⁰ ⪰ 0 per link and the bounds, as cvxpy constraints on δ (each J an
    affine map of the link's 10 entries of δ, one matrix product: quick to compile)."""
    constraints = []
    pi0 = regressor.nominal
    basis = np.stack([pseudo_inertia(np.eye(10)[k]).ravel(order="F") for k in range(10)], axis=1)  # (16, 10)
    for b in range(regressor.nb):
        sl = slice(10 * b, 10 * b + 10)
        J0 = pseudo_inertia(pi0[sl] - fixed[b])
        X = cp.Variable((4, 4), PSD=True)
        J = cp.reshape((basis * scale[sl]) @ delta[sl], (4, 4), order="F")
        constraints.append((1.0 - margin) * J0 + J == X)
    bounded = [k for term in NONNEGATIVE_TERMS for j in range(regressor.nv)
               if (k := regressor.term_index(term, j)) is not None]  # fmt: skip
    if bounded:
        idx = np.array(bounded)
        constraints.append(pi0[idx] + cp.multiply(scale[idx], delta[idx]) >= 0)
    return constraints


def _run(cp, problem) -> str:
    try:
        problem.solve(solver=cp.CLARABEL)
    except cp.error.SolverError:
        return "solver_error"
    return str(problem.status)


def _cvxpy():
    try:
        import cvxpy as cp
    except ImportError as exc:
        raise MissingDependencyError(
            f"the physically consistent fit needs cvxpy and Clarabel ({exc}); pip install 'armtrack[identify]' "
            "(or choose --method wls)"
        ) from None
    if cp.CLARABEL not in cp.installed_solvers():
        raise MissingDependencyError(
            "the physically consistent fit needs the Clarabel solver for cvxpy; pip install 'armtrack[identify]'"
        )
    return cp


__all__ = ["MARGIN", "Consistency", "SolverError", "check_consistency", "consistent_fit", "pseudo_inertia"]
