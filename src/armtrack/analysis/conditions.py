"""The paper's sufficient stability conditions (Section 4, after eq. 28) turned into numbers.

With λ_m, λ_M the extreme eigenvalues of Λ1, k_m, k_M those of K1, l_m the smallest of L_d,
the robot constants m_m, m_M, c_M (:mod:`armtrack.analysis.constants`), v_M ≥ ‖q̇_d(t)‖ and

    V = ½ z1ᵀz1 + ½ z2ᵀ M(q) z2 + ½ q̃̇ᵀ M(q) q̃̇                                      (16)
    η = m_M λ_M²,   ξ = (k_m/2, m_m/2, m_m/2),   S(V0) = Σ_j (V0/ξ_j)^½ = √V0 Σ_j ξ_j^(−½)
    β1 = λ_m − 1
    β2 = k_m − m_M λ_M − η²/2 − c_M v_M
    β3 = m_m l_m − k_M − ½ − c_M v_M

the paper claims local exponential stability of the tracking and velocity-estimation errors
when

    (1) λ_m > 1,   (2) β2 > S(V0),   (3) β3 > S(V0).

Conditions (2) and (3) are increasing in V0 through S alone, so for fixed gains they hold for
every V0 < V0_max = (min(β2, β3) / Σ_j ξ_j^(−½))² (when β1, β2, β3 > 0): the certified region
is the level set {V < V0_max} of (16). These conditions are sufficient, not necessary.

The conditions are evaluated as the paper states them (``form="paper"``). The paper's own
Lemma (its appendix) would instead weight the sum by γ_ij (γ_i1 = c_M λ_M, γ_i2 = γ_i3 = c_M/2)
and V's bound ξ_1 ‖z1‖² ≤ V gives ξ_1 = ½; ``form="lemma"`` evaluates that reading.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import brentq

import armtrack._validation as _validation
from armtrack.errors import ConfigError
from armtrack.gains import (
    Gain,
    GainLike,
    GainSet,  # numbers in sentences, one rule for gains and conditions
)
from armtrack.robot import Robot
from armtrack.simulation.simulate import initial_state
from armtrack.trajectories import Trajectory

from .constants import RobotConstants

FORMS = ("paper", "lemma")


# ---------------------------------------------------------------------------- conditions
@dataclass(frozen=True)
class Conditions:
    """The three sufficient conditions evaluated for one set of constants, gains and V0.

    Attributes:
        beta: (β1, β2, β3).
        S: the term Σ_j (V0/ξ_j)^½ that conditions 2 and 3 add (γ-weighted in ``form="lemma"``).
        margins: (β1, β2 − S, β3 − S); condition i holds iff its margin is > 0.
        holds: the three verdicts; ``certified`` is their conjunction.
        max_certified_V0: the supremum of V0 for which all three hold (0 if none).
        rhs2, rhs3: the right-hand sides m_M λ_M + η²/2 + c_M v_M + S and k_M + ½ + c_M v_M + S.
    """

    lambda_m: float
    lambda_M: float
    k_m: float
    k_M: float
    l_m: float
    m_m: float
    m_M: float
    c_M: float
    v_M: float
    V0: float
    form: str
    eta: float
    xi: tuple[float, float, float]
    gamma: tuple[float, float, float]
    S: float
    beta: tuple[float, float, float]
    margins: tuple[float, float, float]
    holds: tuple[bool, bool, bool]
    certified: bool
    max_certified_V0: float
    rhs2: float = field(repr=False)
    rhs3: float = field(repr=False)

    def to_dict(self) -> dict:
        return {
            "lambda_m": self.lambda_m,
            "lambda_M": self.lambda_M,
            "k_m": self.k_m,
            "k_M": self.k_M,
            "l_m": self.l_m,
            "m_m": self.m_m,
            "m_M": self.m_M,
            "c_M": self.c_M,
            "v_M": self.v_M,
            "V0": self.V0,
            "form": self.form,
            "eta": self.eta,
            "xi": list(self.xi),
            "gamma": list(self.gamma),
            "S": self.S,
            "beta": list(self.beta),
            "margins": list(self.margins),
            "conditions_hold": list(self.holds),
            "certified": self.certified,
            "max_certified_V0": self.max_certified_V0,
        }


def _xi_gamma(form: str, k_m: float, m_m: float, c_M: float, lambda_M: float) -> tuple[np.ndarray, np.ndarray]:
    if form == "paper":
        return np.array([k_m / 2.0, m_m / 2.0, m_m / 2.0]), np.ones(3)
    if form == "lemma":
        return np.array([0.5, m_m / 2.0, m_m / 2.0]), np.array([c_M * lambda_M, c_M / 2.0, c_M / 2.0])
    raise ConfigError(f"form must be one of {FORMS}, got {form!r}")


def check_conditions(
    constants: RobotConstants,
    Lambda1: GainLike | Gain,
    K1: GainLike | Gain,
    L_d: GainLike | Gain,
    v_M: float,
    V0: float,
    *,
    form: str = "paper",
) -> Conditions:
    """Evaluate the three sufficient conditions (Section 4, after eq. 28).

    Args:
        constants: m_m, m_M, c_M of the robot (anything with those attributes and ``nv``).
        Lambda1, K1, L_d: gains (scalar, diagonal or ``(n, n)``), see :class:`GainSet`.
        v_M: bound of ‖q̇_d(t)‖ (rad/s), eq. (25).
        V0: V at the initial state, eq. (16) (see :func:`lyapunov_V`).
        form: ``"paper"`` (as stated) or ``"lemma"`` (γ-weighted, ξ_1 = ½; module docstring).
    """
    gains = GainSet.of(constants.nv, Lambda1, K1, L_d)
    v_M = _validation.real(v_M, "v_M", minimum=0.0, strict=False)
    V0 = _validation.real(V0, "V0", minimum=0.0, strict=False)
    lm, lM = gains.Lambda1.eigmin, gains.Lambda1.eigmax
    km, kM = gains.K1.eigmin, gains.K1.eigmax
    l_m = gains.L_d.eigmin
    m_m, m_M, c_M = float(constants.m_m), float(constants.m_M), float(constants.c_M)
    eta = m_M * lM**2
    xi, gamma = _xi_gamma(form, km, m_m, c_M, lM)
    weight = float(np.sum(gamma / np.sqrt(xi)))  # S(V0) = √V0 · weight
    S = np.sqrt(V0) * weight
    beta = (lm - 1.0, km - m_M * lM - eta**2 / 2.0 - c_M * v_M, m_m * l_m - kM - 0.5 - c_M * v_M)
    margins = (beta[0], beta[1] - S, beta[2] - S)
    holds = tuple(bool(m > 0.0) for m in margins)
    # S grows as √V0, so the conditions hold for V0 < V0_max when β1, β2, β3 > 0
    max_V0 = (min(beta[1], beta[2]) / weight) ** 2 if min(beta) > 0.0 else 0.0
    return Conditions(
        lambda_m=lm,
        lambda_M=lM,
        k_m=km,
        k_M=kM,
        l_m=l_m,
        m_m=m_m,
        m_M=m_M,
        c_M=c_M,
        v_M=v_M,
        V0=V0,
        form=form,
        eta=eta,
        xi=tuple(float(x) for x in xi),  # type: ignore[arg-type]
        gamma=tuple(float(g) for g in gamma),  # type: ignore[arg-type]
        S=float(S),
        beta=tuple(float(b) for b in beta),  # type: ignore[arg-type]
        margins=tuple(float(m) for m in margins),  # type: ignore[arg-type]
        holds=holds,  # type: ignore[arg-type]
        certified=all(holds),
        max_certified_V0=float(max_V0),
        rhs2=float(m_M * lM + eta**2 / 2.0 + c_M * v_M + S),
        rhs3=float(kM + 0.5 + c_M * v_M + S),
    )


def required_k_m(constants: RobotConstants, lambda_M: float, v_M: float, V0: float, *, form: str = "paper") -> float:
    """The k_m at which condition 2 becomes an equality (any larger k_m satisfies it).

    Condition 2 reads k_m − γ_1 (V0/ξ_1)^½ > m_M λ_M + η²/2 + c_M v_M + γ_2 (V0/ξ_2)^½ + γ_3 (V0/ξ_3)^½,
    and in the paper's form ξ_1 = k_m/2, so the left side is k_m − (2 V0 / k_m)^½: increasing
    in k_m, solved by a 1-D root find (Brent) on a bracket where it changes sign.
    """
    v_M = _validation.real(v_M, "v_M", minimum=0.0, strict=False)
    V0 = _validation.real(V0, "V0", minimum=0.0, strict=False)
    m_m, m_M, c_M = constants.m_m, constants.m_M, constants.c_M
    eta = m_M * lambda_M**2
    xi, gamma = _xi_gamma(form, 1.0, m_m, c_M, lambda_M)
    rest = m_M * lambda_M + eta**2 / 2.0 + c_M * v_M + float(np.sum(gamma[1:] * np.sqrt(V0 / xi[1:])))
    if form == "lemma":
        return rest + gamma[0] * np.sqrt(V0 / xi[0])

    def g(k: float) -> float:
        return k - np.sqrt(2.0 * V0 / k) - rest

    if V0 == 0.0:
        return rest
    hi = rest + np.sqrt(2.0 * V0 / rest)
    return float(brentq(g, rest, hi, xtol=1e-12 * hi, rtol=1e-14))


def required_l_m(
    constants: RobotConstants, k_m: float, k_M: float, lambda_M: float, v_M: float, V0: float, *, form: str = "paper"
) -> float:
    """The l_m at which condition 3 becomes an equality: (k_M + ½ + c_M v_M + S(V0)) / m_m."""
    v_M = _validation.real(v_M, "v_M", minimum=0.0, strict=False)
    V0 = _validation.real(V0, "V0", minimum=0.0, strict=False)
    xi, gamma = _xi_gamma(form, k_m, constants.m_m, constants.c_M, lambda_M)
    S = float(np.sum(gamma * np.sqrt(V0 / xi)))
    return (k_M + 0.5 + constants.c_M * v_M + S) / constants.m_m


# ---------------------------------------------------------------------------- V (eq. 16)
def error_coordinates(
    robot: Robot,
    trajectory: Trajectory,
    Lambda1: GainLike | Gain,
    L_d: GainLike | Gain,
    q: object = None,
    v: object = None,
    q_hat: object = None,
    t: float = 0.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(z1, z2, q̃̇) at time ``t``, each ``(nv,)``, for the state (q, q̇, q̂):

        z1 = q ⊖ q_d                     (7)    (rad)
        z2 = q̇ − q̇_r = q̇ − q̇_d + Λ1 z1    (10, 11)  (rad/s)
        q̃̇ = q̇ − q̂̇ = q̇ − q̇_d − L_d (q ⊖ q̂)  (15)  (rad/s)

    ``q``/``q_hat`` are joint coordinates ``(nv,)`` or configurations ``(nq,)``; defaults as in
    :func:`armtrack.simulation.initial_state` (q = neutral, q̇ = 0, q̂ = q).
    """
    trajectory.check_size(robot.nv, f"robot '{robot.name}'")
    Lam = Gain.of(Lambda1, robot.nv, "Lambda1").matrix
    L = Gain.of(L_d, robot.nv, "L_d").matrix
    x0 = initial_state(robot, q, v, q_hat)
    th_d, v_d, _ = trajectory.evaluate(float(t))
    q_d = robot.to_configuration(th_d)
    z1 = robot.difference(q_d, x0.q)
    z2 = x0.v - v_d + Lam @ z1
    qt = x0.v - v_d - L @ robot.difference(x0.q_hat, x0.q)
    return z1, z2, qt


def lyapunov_V(
    robot: Robot,
    trajectory: Trajectory,
    Lambda1: GainLike | Gain,
    L_d: GainLike | Gain,
    q: object = None,
    v: object = None,
    q_hat: object = None,
    t: float = 0.0,
) -> float:
    """V = ½ z1ᵀz1 + ½ z2ᵀ M(q) z2 + ½ q̃̇ᵀ M(q) q̃̇ (eq. 16) at time ``t`` for the state
    (q, q̇, q̂) (see :func:`error_coordinates` for the arguments). Units: J-like (kg·m²/s² for
    the velocity terms; the z1 term is in rad², as in the paper)."""
    z1, z2, qt = error_coordinates(robot, trajectory, Lambda1, L_d, q, v, q_hat, t)
    return _V(robot.mass_matrix(initial_state(robot, q, v, q_hat).q), z1, z2, qt)


def _V(M: np.ndarray, z1: np.ndarray, z2: np.ndarray, qt: np.ndarray) -> float:
    """Eq. (16) from M(q) ``(nv, nv)`` and the errors z1, z2, q̃̇ ``(nv,)``."""
    return float(0.5 * z1 @ z1 + 0.5 * z2 @ M @ z2 + 0.5 * qt @ M @ qt)
