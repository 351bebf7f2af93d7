"""The stability certificate: the paper's Section 4 conditions (after eq. 28) checked for one
robot, gains, reference and initial state, with the numbers a reader can check and a report in
words (:class:`Certificate`; built by :func:`armtrack.analysis.certify`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from armtrack.gains import ValidatedGainSet, _num

from .conditions import Conditions, required_k_m
from .constants import RobotConstants


@dataclass(frozen=True)
class Certificate:
    """The paper's stability conditions checked for one robot, gains, reference and initial state.

    ``conditions`` holds the numbers; ``constants`` the robot constants with where and how
    they were found; ``sampled`` an optional :class:`~armtrack.analysis.sampled.SampledCheck`.
    """

    robot: str
    joint_names: tuple[str, ...]
    constants: RobotConstants
    gains: ValidatedGainSet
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
        lines = self._constants_lines() + self._conditions_lines() + self._region_lines() + self._help_lines()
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

    def _constants_lines(self) -> list[str]:
        """The report's opening: the region, m_m, m_M, c_M with where they were found and how."""
        k, names = self.constants, self.joint_names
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
        return lines

    def _conditions_lines(self) -> list[str]:
        """The gains, v_M, V0, η, ξ and the three conditions with the numbers plugged in."""
        c = self.conditions
        return [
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

    def _region_lines(self) -> list[str]:
        """The certified level set V < V0_max, or why it is empty."""
        c = self.conditions
        if c.max_certified_V0 > 0:
            return [
                f"Certified region: every initial state with V0 < V0_max = {_num(c.max_certified_V0)} "
                "(the level set of eq. 16), with these gains."
            ]
        failing = [str(i + 1) for i in range(3) if c.beta[i] <= 0]
        return [f"Certified region: empty (β{', β'.join(failing)} ≤ 0, so the conditions fail even for V0 = 0)."]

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


def _vec(v: object) -> str:
    if v is None:
        return "—"
    return "[" + ", ".join(f"{float(x):.4g}" for x in np.asarray(v, dtype=float)) + "]"


def _ok(flag: bool) -> str:
    return "holds" if flag else "FAILS"
