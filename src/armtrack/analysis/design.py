"""Gain design from the paper's sufficient conditions: Λ1 = λ I, K1 = k I, L_d = l I.

Given the robot constants m_m, m_M, c_M, the bound v_M of ‖q̇_d‖ and a bound V0 on V (eq. 16)
at the initial state, the three conditions (Section 4, after eq. 28) are solved in order:

1. λ > 1 (condition 1); λ is kept small, because condition 2 grows as η²/2 = m_M² λ⁴/2.
2. Condition 2 with ξ_1 = k/2 reads k − (2 V0/k)^½ > m_M λ + η²/2 + c_M v_M + 2 (2 V0/m_m)^½.
   The left side increases with k, so its root k* is found by a 1-D root find (Brent) and
   k = safety · k*.
3. Condition 3, m_m l > k + ½ + c_M v_M + S(V0) with S = (2V0/k)^½ + 2 (2V0/m_m)^½ now fixed,
   gives l* = (k + ½ + c_M v_M + S)/m_m and l = safety · l*.

``radius`` is either a bound on V0 itself (``radius_kind="V0"``) or a bound r on the Euclidean
norm of the stacked error coordinates (z1, z2, q̃̇) (``radius_kind="errors"``), converted with

    V = ½‖z1‖² + ½ z2ᵀ M z2 + ½ q̃̇ᵀ M q̃̇ ≤ ½ max(1, m_M) r².

For a given initial state, compute V0 with :func:`armtrack.analysis.lyapunov_V`; with
q̂(0) = q(0) and z1(0) = 0 it does not depend on the gains (otherwise z2(0) and q̃̇(0) depend on
Λ1 and L_d, and a V0 computed for other gains is not the right one).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize_scalar

import armtrack._validation as _validation
from armtrack.errors import ConditionError, ConfigError
from armtrack.gains import Gain, GainSet, ValidatedGainSet, _num
from armtrack.parts.controllers import BacksteppingController
from armtrack.parts.observers import LinearVelocityObserver
from armtrack.robot import Robot
from armtrack.simulation import SimulationResult, simulate
from armtrack.trajectories import Trajectory

from .certificate import Certificate
from .certification import certify
from .conditions import check_conditions, required_k_m, required_l_m
from .constants import DEFAULT_SAMPLES, RobotConstants, robot_constants
from .sampled import SampledCheck, sampled_loop_check

RADIUS_KINDS = ("V0", "errors")
#: Default λ of Λ1 = λ I: above 1 (condition 1) with margin, small because η grows as λ².
DEFAULT_LAMBDA = 1.5
#: Default factor by which k and l exceed the values where conditions 2 and 3 are equalities.
DEFAULT_SAFETY = 1.2


@dataclass(frozen=True)
class GainDesign:
    """Gains proposed by :func:`design_gains`, with their certificate.

    Attributes:
        gains: Λ1, K1, L_d (:class:`GainSet`); also as :attr:`Lambda1`, :attr:`K1`, :attr:`L_d`.
        certificate: the :class:`Certificate` of these gains for V0 = ``V0_bound``
            (``certificate.certified`` is True).
        radius, radius_kind: what was asked; ``V0_bound`` the bound on V (eq. 16) it means.
        k_root, l_root: the k and l at which conditions 2 and 3 are equalities.
        safety: the factor k/k_root = l/l_root.
        steps: the design steps, as sentences with the numbers.
        sampled: the sampled-loop check at ``rate`` if one was asked, else ``None``.
    """

    robot: Robot = field(repr=False)
    trajectory: Trajectory = field(repr=False)
    gains: ValidatedGainSet
    certificate: Certificate = field(repr=False)
    radius: float
    radius_kind: str
    V0_bound: float
    k_root: float
    l_root: float
    safety: float
    t_final: float
    steps: tuple[str, ...] = field(repr=False)
    sampled: SampledCheck | None = field(default=None, repr=False)

    @property
    def Lambda1(self) -> Gain:
        return self.gains.Lambda1

    @property
    def K1(self) -> Gain:
        return self.gains.K1

    @property
    def L_d(self) -> Gain:
        return self.gains.L_d

    def controller(self) -> BacksteppingController:
        """The backstepping controller (eq. 14) with the designed Λ1, K1."""
        return BacksteppingController(self.robot, self.gains.Lambda1, self.gains.K1)

    def observer(self, discretization: str = "euler") -> LinearVelocityObserver:
        """The linear observer (eq. 15) with the designed L_d."""
        return LinearVelocityObserver(self.robot, self.gains.L_d, discretization=discretization)

    def simulate(
        self,
        *,
        t_final: float | None = None,
        mode: str = "continuous",
        discretization: str = "euler",
        **kwargs,
    ) -> SimulationResult:
        """Simulate the closed loop with the designed gains (see :func:`armtrack.simulate`;
        ``q0``, ``v0``, ``q_hat0``, ``rate``, ``rtol`` … are passed through). ``t_final``
        defaults to the design's horizon. Large gains make the continuous ODE stiff: its
        explicit solver then takes steps of about 1/l seconds."""
        return simulate(
            self.robot,
            self.trajectory,
            self.controller(),
            self.observer(discretization),
            t_final=self.t_final if t_final is None else t_final,
            mode=mode,
            **kwargs,
        )

    def to_dict(self) -> dict:
        out = {
            "gains": self.gains.to_dict(),
            "Lambda1": self.gains.Lambda1.eigmin,
            "K1": self.gains.K1.eigmin,
            "L_d": self.gains.L_d.eigmin,
            "radius": self.radius,
            "radius_kind": self.radius_kind,
            "V0_bound": self.V0_bound,
            "k_root": self.k_root,
            "l_root": self.l_root,
            "safety": self.safety,
            "steps": list(self.steps),
            "certificate": self.certificate.to_dict(),
        }
        if self.sampled is not None:
            out["sampled_loop"] = self.sampled.to_dict()
        return out

    def report(self) -> str:
        lines = [f"Gain design for robot '{self.robot.name}': {self.gains.describe()}", *self.steps]
        if self.sampled is not None:
            lines.append(self.sampled.summary())
        return "\n".join(lines)


def _v0_bound(radius: float, kind: str, constants: RobotConstants) -> tuple[float, str]:
    if kind not in RADIUS_KINDS:
        raise ConfigError(f"radius_kind must be one of {RADIUS_KINDS}, got {kind!r}")
    radius = _validation.real(radius, "radius", minimum=0.0)
    if kind == "V0":
        return radius, f"V0 ≤ {_num(radius)} (a bound on V, eq. 16)"
    V0 = 0.5 * max(1.0, constants.m_M) * radius**2
    return V0, (
        f"‖(z1, z2, q̃̇)‖ ≤ {_num(radius)} ⇒ V0 ≤ ½ max(1, m_M) r² = ½·{_num(max(1.0, constants.m_M))}·"
        f"{_num(radius)}² = {_num(V0)}"
    )


def _largest_v0(constants: RobotConstants, lam: float, v_M: float, max_gain: float) -> tuple[float, float]:
    """The largest V0 certifiable with Λ1 = lam I, K1 = k I, L_d = max_gain I, k ≤ max_gain."""

    def neg_v0(k: float) -> float:
        return -check_conditions(constants, lam, k, max_gain, v_M, 0.0).max_certified_V0

    res = minimize_scalar(neg_v0, bounds=(1e-9 * max_gain, max_gain), method="bounded", options={"xatol": 1e-9})
    return float(-res.fun), float(res.x)


def _checked_lambda(Lambda1: float) -> float:
    """λ of Λ1 = λ I (1/s), which condition 1 needs above 1."""
    lam = _validation.real(Lambda1, "Lambda1", expected="λ of Λ1 = λ I (1/s)")
    if lam <= 1.0:
        raise ConditionError(
            f"condition 1 needs λ_m > 1 and Λ1 = {Lambda1!r} I does not satisfy it; choose Lambda1 > 1 "
            f"(default {DEFAULT_LAMBDA})"
        )
    return lam


def _design_steps(
    constants: RobotConstants,
    v0_text: str,
    V0: float,
    v_M: float,
    t_final: float,
    lam: float,
    safety: float,
    k: tuple[float, float],
    ell: tuple[float, float],
) -> tuple[str, ...]:
    """The design's steps in words: ``k`` and ``ell`` are (root, chosen value) of K1 and L_d."""
    m_m, m_M, c_M = constants.m_m, constants.m_M, constants.c_M
    (k_root, k_val), (l_root, l_val) = k, ell
    eta = m_M * lam**2
    return (
        f"radius: {v0_text}; v_M = {_num(v_M)} rad/s over [0, {_num(t_final)}] s; "
        f"m_m = {_num(m_m)}, m_M = {_num(m_M)}, c_M = {_num(c_M)}",
        f"condition 1: λ = {_num(lam)} > 1",
        f"condition 2: k − (2V0/k)^½ > m_M λ + η²/2 + c_M v_M + 2(2V0/m_m)^½ = {_num(m_M * lam)} + "
        f"{_num(eta**2 / 2)} + {_num(c_M * v_M)} + {_num(2 * np.sqrt(2 * V0 / m_m))}; root k* = {_num(k_root)} "
        f"(Brent); k = {_num(safety)}·k* = {_num(k_val)}",
        f"condition 3: l* = (k + ½ + c_M v_M + S)/m_m = {_num(l_root)}; l = {_num(safety)}·l* = {_num(l_val)}",
    )


def _best_within(constants: RobotConstants, lam: float, v_M: float, max_gain: float) -> str:
    """What gains ≤ ``max_gain`` can certify, in words, for the message of a refused design."""
    best_v0, best_k = _largest_v0(constants, lam, v_M, max_gain)
    if best_v0 > 0.0:
        return (
            f"the largest certifiable V0 is {_num(best_v0)} (K1 = {_num(best_k)} I, L_d = {_num(max_gain)} I, "
            "margins just above 0); raise max_gain, lower λ toward 1 or shrink the radius below that"
        )
    k0 = required_k_m(constants, lam, v_M, 0.0)
    l0 = required_l_m(constants, k0, k0, lam, v_M, 0.0)
    return (
        f"no V0 at all is certifiable: even V0 → 0 needs K1 > {_num(k0)} and L_d > {_num(l0)}; raise "
        "max_gain or lower λ toward 1 (a smaller radius does not help)"
    )


def _stable_sampled_loop(
    robot: Robot, trajectory: Trajectory, gains: ValidatedGainSet, rate: float, t_final: float, discretization: str
) -> SampledCheck:
    """The sampled-loop check of the designed gains at ``rate`` (Hz); refused when ρ ≥ 1."""
    sampled = sampled_loop_check(
        robot, trajectory, gains.Lambda1, gains.K1, gains.L_d, rate, t_final=t_final, discretization=discretization
    )
    if not sampled.stable:
        need = "" if sampled.rate_min is None else f" it needs a rate ≥ {sampled.rate_min:.5g} Hz"
        lam, k, ell = (float(g.matrix[0, 0]) for g in (gains.Lambda1, gains.K1, gains.L_d))
        raise ConditionError(
            f"the certified gains Λ1 = {_num(lam)} I, K1 = {_num(k)} I, L_d = {_num(ell)} I make the sampled "
            f"loop at {rate:g} Hz unstable (spectral radius ρ = {sampled.rho:.4g} ≥ 1);{need}. Raise the rate, "
            "shrink the radius (smaller gains) or try discretization='exact' for the observer"
        )
    return sampled


def design_gains(
    robot: Robot,
    trajectory: Trajectory,
    radius: float,
    *,
    radius_kind: str = "V0",
    t_final: float = 10.0,
    Lambda1: float = DEFAULT_LAMBDA,
    safety: float = DEFAULT_SAFETY,
    max_gain: float | None = None,
    rate: float | None = None,
    discretization: str = "euler",
    constants: RobotConstants | None = None,
    region: tuple[object, object] | None = None,
    samples: int = DEFAULT_SAMPLES,
    seed: int = 0,
) -> GainDesign:
    """Propose Λ1 = λ I, K1 = k I, L_d = l I that satisfy the paper's three conditions.

    Args:
        robot, trajectory: the arm and its reference; v_M is the bound of ‖q̇_d‖ on [0, t_final].
        radius: the initial-state radius, see ``radius_kind`` and the module docstring.
        radius_kind: ``"V0"`` (a bound on V, eq. 16) or ``"errors"`` (a bound on ‖(z1, z2, q̃̇)‖).
        t_final: horizon (s) for v_M and for :meth:`GainDesign.simulate`.
        Lambda1: λ (1/s), must exceed 1.
        safety: k = safety · k*, l = safety · l* (must exceed 1).
        max_gain: optional upper bound on k and l (actuator or sampling limits).
        rate: optional sampling rate (Hz): the sampled loop is checked with the designed gains.
        discretization: observer rule for that check (``"euler"`` or ``"exact"``).
        constants, region, samples, seed: robot constants (computed if not given).

    Raises:
        ConditionError: no gains of this form satisfy the conditions under the constraints
            (λ ≤ 1, gains above ``max_gain``, or a sampled loop unstable at ``rate``); the
            message says what limits the design and what would be needed.
    """
    trajectory.check_size(robot.nv, f"robot '{robot.name}'")
    t_final = _validation.real(t_final, "t_final", minimum=0.0, expected="a positive number of seconds")
    lam = _checked_lambda(Lambda1)
    safety = _validation.real(safety, "safety", minimum=1.0, expected="a number > 1 (k and l above their limits)")
    if max_gain is not None:
        max_gain = _validation.real(max_gain, "max_gain", minimum=0.0)
    if rate is not None:
        rate = _validation.real(rate, "rate", minimum=0.0, expected="a positive frequency in Hz")
    if constants is None:
        constants = robot_constants(robot, region, samples=samples, seed=seed)
    elif region is not None:
        raise ConfigError("give either constants or a region to search them over, not both (constants.region is used)")
    request = _Request(radius, radius_kind, float(t_final), lam, safety, max_gain, rate, discretization)
    return _design(robot, trajectory, constants, request)


@dataclass(frozen=True)
class _Request:
    """What :func:`design_gains` was asked, checked: the radius and its kind, t_final (s), λ
    (1/s), the safety factor, the largest gain allowed and the rate (Hz) of the sampled check."""

    radius: float
    radius_kind: str
    t_final: float
    lam: float
    safety: float
    max_gain: float | None
    rate: float | None
    discretization: str


def _design(robot: Robot, trajectory: Trajectory, constants: RobotConstants, ask: _Request) -> GainDesign:
    """Conditions 2 and 3 solved in order for k and l (times the safety factor), within
    ``max_gain``, certified, and the sampled loop checked at the rate when one is given."""
    V0, v0_text = _v0_bound(ask.radius, ask.radius_kind, constants)
    v_M = trajectory.velocity_bound(0.0, ask.t_final)
    lam, safety, max_gain, t_final = ask.lam, ask.safety, ask.max_gain, ask.t_final
    k_root = required_k_m(constants, lam, v_M, V0)
    k = safety * k_root
    l_root = required_l_m(constants, k, k, lam, v_M, V0)
    ell = safety * l_root  # l of L_d = l I
    steps = _design_steps(constants, v0_text, V0, v_M, t_final, lam, safety, (k_root, k), (l_root, ell))
    if max_gain is not None and max(k, ell) > max_gain:
        best = _best_within(constants, lam, v_M, max_gain)
        raise ConditionError(
            f"no gains with K1, L_d ≤ {_num(max_gain)} satisfy the conditions for V0 = {_num(V0)}: they need "
            f"K1 = {_num(k)} and L_d = {_num(ell)} (k* = {_num(k_root)}, l* = {_num(l_root)}, safety "
            f"{_num(safety)}). With λ = {_num(lam)} and gains ≤ {_num(max_gain)}, {best}"
        )
    gains = GainSet.of(robot.nv, lam, k, ell)
    cert = certify(robot, trajectory, gains.Lambda1, gains.K1, gains.L_d, t_final=t_final, constants=constants,
                   V0=V0, trajectory_label=type(trajectory).__name__)  # fmt: skip
    if not cert.certified:  # pragma: no cover - the construction above guarantees it
        raise ConditionError(f"internal error: the designed gains are not certified: {cert.verdict()}")
    sampled = None
    if ask.rate is not None:
        sampled = _stable_sampled_loop(robot, trajectory, gains, ask.rate, t_final, ask.discretization)
        cert = cert.with_sampled(sampled)
    return GainDesign(
        robot=robot,
        trajectory=trajectory,
        gains=gains,
        certificate=cert,
        radius=float(ask.radius),
        radius_kind=ask.radius_kind,
        V0_bound=float(V0),
        k_root=float(k_root),
        l_root=float(l_root),
        safety=safety,
        t_final=t_final,
        steps=steps,
        sampled=sampled,
    )
