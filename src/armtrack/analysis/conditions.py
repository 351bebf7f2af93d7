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
    PAPER_K1,
    PAPER_LAMBDA1,
    PAPER_LD,
    Gain,
    GainLike,
    GainSet,
    _num,  # numbers in sentences, one rule for gains and conditions
)
from armtrack.robot import Robot
from armtrack.simulation.simulate import initial_state
from armtrack.trajectories import Trajectory, paper_case
from armtrack.trajectories.spec import LIMIT_CHECK_DT

from .constants import DEFAULT_SAMPLES, RobotConstants, robot_constants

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


# ---------------------------------------------------------------------------- certificate
@dataclass(frozen=True)
class Certificate:
    """The paper's stability conditions checked for one robot, gains, reference and initial state.

    ``conditions`` holds the numbers; ``constants`` the robot constants with where and how
    they were found; ``sampled`` an optional :class:`~armtrack.analysis.sampled.SampledCheck`.
    """

    robot: str
    joint_names: tuple[str, ...]
    constants: RobotConstants
    gains: GainSet
    trajectory: str
    t_final: float
    initial_state: dict | None
    errors: dict | None
    conditions: Conditions
    k_m_required: float
    l_m_required: float
    lemma: Conditions = field(repr=False)
    sampled: object | None = None

    @property
    def certified(self) -> bool:
        return self.conditions.certified

    @property
    def max_certified_V0(self) -> float:
        return self.conditions.max_certified_V0

    @property
    def V0(self) -> float:
        return self.conditions.V0

    def with_sampled(self, sampled: object) -> Certificate:
        """A copy carrying a sampled-loop check (:func:`armtrack.analysis.sampled_loop_check`)."""
        from dataclasses import replace

        return replace(self, sampled=sampled)

    def to_dict(self) -> dict:
        c = self.conditions
        out = {
            "robot": self.robot,
            "joint_names": list(self.joint_names),
            "certified": c.certified,
            "m_m": c.m_m,
            "m_M": c.m_M,
            "c_M": c.c_M,
            "v_M": c.v_M,
            "V0": c.V0,
            "beta": list(c.beta),
            "margins": list(c.margins),
            "conditions_hold": list(c.holds),
            "max_certified_V0": c.max_certified_V0,
            "eta": c.eta,
            "xi": list(c.xi),
            "S": c.S,
            "k_m_required": self.k_m_required,
            "l_m_required": self.l_m_required,
            "gains": self.gains.to_dict(),
            "trajectory": self.trajectory,
            "t_final": self.t_final,
            "initial_state": self.initial_state,
            "initial_errors": self.errors,
            "where_found": {k: v.to_dict() for k, v in self.constants.where.items()},
            "search": list(self.constants.search),
            "region": self.constants.region.to_dict(),
            "dropped_joints": {k: list(v) for k, v in self.constants.dropped.items()},
            "form": c.form,
            "lemma_form": self.lemma.to_dict(),
            "verdict": self.verdict(),
        }
        if self.sampled is not None:
            out["sampled_loop"] = self.sampled.to_dict()  # type: ignore[attr-defined]
        return out

    # ------------------------------------------------------------------ text
    def verdict(self) -> str:
        """One sentence a reader can check against the numbers."""
        c = self.conditions
        if c.certified:
            return (
                f"Certified: all three conditions hold (margins {_num(c.margins[0])}, {_num(c.margins[1])}, "
                f"{_num(c.margins[2])}); V0 = {_num(c.V0)} < V0_max = {_num(c.max_certified_V0)}"
            )
        parts = []
        if not c.holds[0]:
            parts.append(f"condition 1 requires λ_m = {_num(c.lambda_m)} > 1")
        if not c.holds[1]:
            parts.append(
                f"condition 2 requires k_m = {_num(c.k_m)} > m_M λ_M + η²/2 + c_M v_M + Σ_j (V0/ξ_j)^½ = "
                f"{_num(c.rhs2)}; margin {_num(c.margins[1])}"
            )
        if not c.holds[2]:
            parts.append(
                f"condition 3 requires m_m l_m = {_num(c.m_m * c.l_m)} > k_M + ½ + c_M v_M + Σ_j (V0/ξ_j)^½ = "
                f"{_num(c.rhs3)}; margin {_num(c.margins[2])}"
            )
        return "Not certified: " + "; ".join(parts)

    def report(self) -> str:
        """A readable report: constants (where found, how), each condition with the numbers
        plugged in, the verdict and what would help."""
        c, k = self.conditions, self.constants
        names = self.joint_names
        lines = [
            f"Stability certificate for robot '{self.robot}' ({len(names)} joints)",
            "Sufficient conditions of the paper's Section 4 (Lyapunov function V of eq. 16, Lemma of Wen & "
            "Bayard): sufficient, not necessary.",
            "",
            f"Robot constants over the region ({k.region.source}):",
        ]
        lines += [
            f"  {n}: [{_num(lo)}, {_num(hi)}]" for n, lo, hi in zip(names, k.region.lower, k.region.upper, strict=True)
        ]
        lines += [f"  ({note})" for note in k.region.notes]
        w = k.where
        lines += [
            f"  m_m = {_num(k.m_m)}  (smallest eigenvalue of M(q)), at θ = {_vec(w['m_m'].theta)}",
            f"  m_M = {_num(k.m_M)}  (largest eigenvalue of M(q)), at θ = {_vec(w['m_M'].theta)}",
            f"  c_M = {_num(k.c_M)}  (largest ‖C(q, x)‖₂/‖x‖), at θ = {_vec(w['c_M'].theta)}, x = {_vec(w['c_M'].x)}",
        ]
        if any(k.dropped.values()):
            lines.append(
                f"  joints without effect on M: {list(k.dropped['M']) or 'none'}; on C: "
                f"{list(k.dropped['C']) or 'none'} (their θ entries above are arbitrary)"
            )
        lines.append("  How they were searched:")
        lines += [f"    - {s}" for s in k.search]
        lines.append(
            "  These are search results, not proofs: the true m_m may be smaller and m_M, c_M larger. "
            "The certificate assumes q stays in this region."
        )
        lines += [
            "",
            f"Gains: {self.gains.describe()}  →  λ_m = {_num(c.lambda_m)}, λ_M = {_num(c.lambda_M)}, "
            f"k_m = {_num(c.k_m)}, k_M = {_num(c.k_M)}, l_m = {_num(c.l_m)}",
            f"Reference: {self.trajectory}; v_M = max ‖q̇_d(t)‖ over [0, {_num(self.t_final)}] s = {_num(c.v_M)} rad/s",
            self._v0_line(),
            f"η = m_M λ_M² = {_num(c.eta)};  ξ = (k_m/2, m_m/2, m_m/2) = ({', '.join(_num(x) for x in c.xi)});  "
            f"Σ_j (V0/ξ_j)^½ = {_num(c.S)}",
            "",
            "Condition 1: λ_m > 1",
            f"  {_num(c.lambda_m)} > 1    margin {_num(c.margins[0])}    {_ok(c.holds[0])}",
            "Condition 2: k_m > m_M λ_M + η²/2 + c_M v_M + Σ_j (V0/ξ_j)^½",
            f"  {_num(c.k_m)} > {_num(c.m_M * c.lambda_M)} + {_num(c.eta**2 / 2)} + {_num(c.c_M * c.v_M)} + "
            f"{_num(c.S)} = {_num(c.rhs2)}    margin {_num(c.margins[1])}    {_ok(c.holds[1])}",
            "Condition 3: m_m l_m > k_M + ½ + c_M v_M + Σ_j (V0/ξ_j)^½",
            f"  {_num(c.m_m)}·{_num(c.l_m)} = {_num(c.m_m * c.l_m)} > {_num(c.k_M)} + 0.5 + {_num(c.c_M * c.v_M)} + "
            f"{_num(c.S)} = {_num(c.rhs3)}    margin {_num(c.margins[2])}    {_ok(c.holds[2])}",
            "",
            f"Verdict: {self.verdict()}.",
        ]
        if c.max_certified_V0 > 0:
            lines.append(
                f"Certified region: every initial state with V0 < V0_max = {_num(c.max_certified_V0)} "
                "(the level set of eq. 16), with these gains."
            )
        else:
            failing = [str(i + 1) for i in range(3) if c.beta[i] <= 0]
            lines.append(
                f"Certified region: empty (β{', β'.join(failing)} ≤ 0, so the conditions fail even for V0 = 0)."
            )
        lines += self._help_lines()
        if self.sampled is not None:
            lines += ["", self.sampled.summary()]  # type: ignore[attr-defined]
        lem = self.lemma
        lines += [
            "",
            "Note: the conditions are checked as the paper states them. Its Lemma would weight the terms of "
            "Σ_j by γ_i1 = c_M λ_M, γ_i2 = γ_i3 = c_M/2 and, from V ≥ ½‖z1‖², use ξ_1 = ½; read that way: "
            f"margins ({_num(lem.margins[1])}, {_num(lem.margins[2])}) for conditions 2 and 3, "
            f"V0_max = {_num(lem.max_certified_V0)}.",
        ]
        return "\n".join(lines)

    def _v0_line(self) -> str:
        c = self.conditions
        if self.errors is None:
            return f"V0 = {_num(c.V0)}: a bound on V (eq. 16), covering every initial state with V ≤ V0"
        e = self.errors
        return (
            f"Initial errors (eqs. 7, 10, 15): z1(0) = {_vec(e['z1'])}, z2(0) = {_vec(e['z2'])}, "
            f"q̃̇(0) = {_vec(e['qt_dot'])}\nV0 = ½‖z1‖² + ½ z2ᵀM z2 + ½ q̃̇ᵀM q̃̇ (eq. 16) = {_num(c.V0)}"
        )

    def _help_lines(self) -> list[str]:
        c = self.conditions
        if c.certified:
            return []
        out = ["What would help:"]
        if not c.holds[0]:
            out.append(f"  - condition 1: choose Λ1 with λ_m > 1 (now {_num(c.lambda_m)}).")
        if not c.holds[1]:
            msg = (
                f"  - condition 2: K1 with k_m > {_num(self.k_m_required)} (now {_num(c.k_m)}), keeping Λ1 and V0; "
                f"η²/2 = m_M² λ_M⁴/2 = {_num(c.eta**2 / 2)} grows as λ_M⁴"
            )
            if c.lambda_M > 1.2:
                k12 = required_k_m(self.constants, 1.2, c.v_M, c.V0, form=c.form)
                msg += f", so λ_M = 1.2 would need only k_m > {_num(k12)}"
            out.append(msg + ".")
        if not c.holds[2]:
            out.append(
                f"  - condition 3: L_d with l_m > {_num(self.l_m_required)} (now {_num(c.l_m)}) for the K1 needed "
                f"by condition 2 (k_m = k_M = {_num(max(c.k_M, self.k_m_required))}); small m_m = {_num(c.m_m)} "
                "makes this large."
            )
        out.append("  - armtrack.analysis.design_gains proposes Λ1, K1, L_d that satisfy all three for a given V0.")
        return out


def _check_in_region(
    robot: Robot, constants: RobotConstants, trajectory: Trajectory, t_final: float, q0: np.ndarray | None
) -> None:
    """Raise unless q_d(t), t ∈ [0, t_final] (on a 1 ms grid), and q0 lie in the box the constants
    were searched over: outside it m_m, m_M, c_M are not bounds, and the certificate says nothing.

    Joints without effect on M and C are not checked, nor revolute/continuous joints whose box
    spans the full circle (M and C are 2π-periodic in them); other angles are compared modulo 2π.
    """
    box = constants.region
    free = set(constants.dropped.get("M", ())) & set(constants.dropped.get("C", ()))
    idx, periodic = [], []
    for j in robot.joints:
        i = j.idx_v
        rotary = j.kind in ("revolute", "continuous")
        if j.name in free or (rotary and box.upper[i] - box.lower[i] >= 2.0 * np.pi - 1e-9):
            continue
        idx.append(i)
        periodic.append(rotary)
    if not idx:
        return
    idx_a, per = np.array(idx), np.array(periodic)
    lo, hi = box.lower[idx_a], box.upper[idx_a]
    tol = 1e-9

    def outside(theta: np.ndarray) -> np.ndarray:
        th = theta[..., idx_a]
        th = np.where(per, lo + np.mod(th - lo + tol, 2.0 * np.pi) - tol, th)
        return (th < lo - tol) | (th > hi + tol)

    def where(col: int) -> tuple[str, str]:
        i = idx_a[col]
        return f"joint '{robot.joint_names[i]}'", f"[{_num(box.lower[i])}, {_num(box.upper[i])}]"

    ts = np.linspace(0.0, t_final, max(2, int(np.ceil(t_final / LIMIT_CHECK_DT)) + 1))
    th_d = trajectory.evaluate_many(ts)[0]
    bad = outside(th_d)
    if bad.any():
        k, col = np.argwhere(bad)[0]
        joint, interval = where(col)
        raise ConfigError(
            f"the reference leaves the region the robot constants were searched over ({box.source}): {joint} "
            f"has q_d = {th_d[k, idx_a[col]]:.6g} at t = {ts[k]:.4g} s, outside {interval}. m_m, m_M and c_M "
            "bound M and C only inside that region, so no certificate follows; change the reference (offset, "
            "amplitude, goal) or t_final, or give a region that contains it"
        )
    if q0 is not None:
        theta0 = robot.to_coordinates(q0)
        bad0 = outside(theta0)
        if bad0.any():
            col = int(np.flatnonzero(bad0)[0])
            joint, interval = where(col)
            raise ConfigError(
                f"the initial state leaves the region the robot constants were searched over ({box.source}): "
                f"{joint} starts at q0 = {theta0[idx_a[col]]:.6g}, outside {interval} (q0 defaults to 0 in every "
                "joint coordinate); start inside it (e.g. q0 = q_d(0) or robot.reference_configuration()) or give "
                "a region that contains it"
            )


def certify(
    robot: Robot,
    trajectory: Trajectory,
    Lambda1: GainLike | Gain = PAPER_LAMBDA1,
    K1: GainLike | Gain = PAPER_K1,
    L_d: GainLike | Gain = PAPER_LD,
    q0: object = None,
    v0: object = None,
    q_hat0: object = None,
    t_final: float = 10.0,
    region: tuple[object, object] | None = None,
    seed: int = 0,
    *,
    constants: RobotConstants | None = None,
    samples: int = DEFAULT_SAMPLES,
    trajectory_label: str | None = None,
    form: str = "paper",
    V0: float | None = None,
) -> Certificate:
    """Check the paper's sufficient conditions for ``robot`` tracking ``trajectory``.

    Args:
        robot, trajectory: the arm and its reference (joint coordinates, ``robot.nv`` of them).
        Lambda1, K1, L_d: gains; default the paper's 2, 30, 30 (times I).
        q0, v0, q_hat0: initial state (joint coordinates ``(nv,)`` or configurations ``(nq,)``);
            default the documented one (q0 = 0, q̇0 = 0, q̂0 = q0), as in :func:`armtrack.simulate`.
        t_final: v_M is the bound of ‖q̇_d‖ over [0, t_final] (s).
        region, seed, samples: passed to :func:`robot_constants` (unless ``constants`` is given).
        constants: precomputed robot constants (skips the search).
        trajectory_label: how the report names the reference (default: its class name).
        form: ``"paper"`` (default) or ``"lemma"``, see the module docstring.
        V0: check for this value of V (eq. 16) instead of the initial state's (e.g. a design
            bound: the certificate then covers every initial state with V ≤ V0).

    Raises:
        ConfigError: bad numbers, an initial state together with ``V0``, ``constants`` together
            with ``region``, or a reference q_d(t) on [0, t_final] or initial q0 outside the region
            the constants were searched over (there they bound nothing).
    """
    trajectory.check_size(robot.nv, f"robot '{robot.name}'")
    t_final = _validation.real(t_final, "t_final", minimum=0.0, expected="a positive number of seconds")
    gains = GainSet.of(robot.nv, Lambda1, K1, L_d)
    if form not in FORMS:
        raise ConfigError(f"form must be one of {FORMS}, got {form!r}")
    if V0 is None:
        x0 = initial_state(robot, q0, v0, q_hat0)
    else:
        V0 = _validation.real(V0, "V0", minimum=0.0, strict=False)
    if V0 is not None and (q0 is not None or v0 is not None or q_hat0 is not None):
        raise ConfigError("give either an initial state (q0, v0, q_hat0) or V0, not both")
    if constants is None:
        constants = robot_constants(robot, region, samples=samples, seed=seed)
    elif region is not None:
        raise ConfigError("give either constants or a region to search them over, not both (constants.region is used)")
    elif constants.nv != robot.nv:
        raise ConfigError(f"constants are for {constants.nv} joints, robot '{robot.name}' has {robot.nv}")
    _check_in_region(robot, constants, trajectory, t_final, None if V0 is not None else x0.q)
    v_M = trajectory.velocity_bound(0.0, t_final)
    if V0 is None:
        z1, z2, qt = error_coordinates(robot, trajectory, gains.Lambda1, gains.L_d, x0.q, x0.v, x0.q_hat)
        V0 = _V(robot.mass_matrix(x0.q), z1, z2, qt)
        start = {
            "q0": robot.to_coordinates(x0.q).tolist(),
            "v0": x0.v.tolist(),
            "q_hat0": robot.to_coordinates(x0.q_hat).tolist(),
        }
        errors = {"z1": z1.tolist(), "z2": z2.tolist(), "qt_dot": qt.tolist()}
    else:
        start, errors = None, None
    cond = check_conditions(constants, gains.Lambda1, gains.K1, gains.L_d, v_M, V0, form=form)
    lemma = check_conditions(constants, gains.Lambda1, gains.K1, gains.L_d, v_M, V0, form="lemma")
    k_req = required_k_m(constants, cond.lambda_M, v_M, V0, form=form)
    l_req = required_l_m(constants, max(cond.k_m, k_req), max(cond.k_M, k_req), cond.lambda_M, v_M, V0, form=form)
    return Certificate(
        robot=robot.name,
        joint_names=robot.joint_names,
        constants=constants,
        gains=gains,
        trajectory=trajectory_label or type(trajectory).__name__,
        t_final=t_final,
        initial_state=start,
        errors=errors,
        conditions=cond,
        k_m_required=float(k_req),
        l_m_required=float(l_req),
        lemma=lemma,
    )


def paper_certificate_summary(*, samples: int = DEFAULT_SAMPLES, seed: int = 0) -> dict:
    """The certificate of the paper's own example: the two-link arm, Λ1 = 2 I, K1 = 30 I,
    L_d = 30 I, Cases 1 and 2, the documented initial state q0 = q̇0 = q̂0 = 0, 10 s.

    Returns ``{"case1": {...}, "case2": {...}, "verdict": "..."}``; each case holds the main
    numbers of :meth:`Certificate.to_dict` and its own ``verdict``.
    """
    robot = Robot.paper_arm()
    constants = robot_constants(robot, samples=samples, seed=seed)
    keys = (
        "certified",
        "m_m",
        "m_M",
        "c_M",
        "v_M",
        "V0",
        "beta",
        "margins",
        "conditions_hold",
        "max_certified_V0",
        "eta",
        "S",
        "k_m_required",
        "l_m_required",
        "verdict",
    )
    out: dict = {"gains": {"Lambda1": PAPER_LAMBDA1, "K1": PAPER_K1, "L_d": PAPER_LD}}
    verdicts = []
    for case in (1, 2):
        cert = certify(robot, paper_case(case, robot.nv), constants=constants, trajectory_label=f"paper Case {case}")
        d = cert.to_dict()
        out[f"case{case}"] = {k: d[k] for k in keys}
        verdicts.append(f"Case {case}: {cert.verdict()}")
    out["verdict"] = ". ".join(verdicts) + "."
    return out


# ---------------------------------------------------------------------------- formatting


def _vec(v: object) -> str:
    if v is None:
        return "—"
    return "[" + ", ".join(f"{float(x):.4g}" for x in np.asarray(v, dtype=float)) + "]"


def _ok(flag: bool) -> str:
    return "holds" if flag else "FAILS"
