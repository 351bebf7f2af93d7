"""Integral backstepping: eq. (14) with an integral of the position error in its reference velocity.

With the state ξ = ∫₀ᵗ z1 ds ``(nv,)`` (rad·s),

    z1  = q − q_d                                          (7)
    q̇_r = q̇_d − Λ1 z1 − Λ_I ξ                               (11) with the integral term
    τ   = M(q) q̈_d + C(q, q̂̇) q̇_r − z1 − K1 (q̂̇ − q̇_r) + G(q)    (14) on this q̇_r
    ξ̇   = z1  (conditional integration: frozen per joint while saturated and winding up)

A constant unmodelled torque then leaves no steady position error (the integral term holds it);
the Lyapunov function V = ½ z1ᵀz1 + ½ ξᵀ Λ_I ξ + ½ z2ᵀ M z2 and what it proves are in
docs/derivations.md (section "Integral backstepping").

Anti-windup: with the actuator's limits τ_max given (``limits``), ξ_j stops integrating while
the commanded u_j is at or beyond ±τ_max,j and z1_j would drive it further out (u_j z1_j < 0:
ξ_j enters u through −K1 Λ_I ξ, so a growing ξ_j lowers u_j).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

import armtrack._validation as _validation
from armtrack.errors import ConfigError
from armtrack.gains import PAPER_K1, PAPER_LAMBDA1, Gain, GainLike
from armtrack.parts.compiled import IntegralBacksteppingForm, changes_rule
from armtrack.parts.controllers.backstepping import BacksteppingController
from armtrack.parts.controllers.stateful import StatefulController, StatefulRun
from armtrack.parts.gain_ops import gain_product
from armtrack.parts.parameters import Kind, declare
from armtrack.reference import Reference
from armtrack.robot import Robot


def torque_limits(robot: Robot, limits: object, who: str) -> np.ndarray | None:
    """τ_max ``(nv,)`` (N·m) from ``limits``: None, ``"urdf"``/``"effort"`` (the robot's effort
    limits), or one number or one per joint (> 0)."""
    if limits is None or (isinstance(limits, str) and limits == "none"):
        return None
    if isinstance(limits, str):
        if limits not in ("urdf", "effort"):
            raise ConfigError(f"{who}: limits must be 'urdf', 'effort', 'none' or N·m values, got {limits!r}")
        lim = np.asarray(robot.effort_limits, dtype=float)
    else:
        lim = _validation.per_joint(limits, robot.nv, "limits", labels=robot.joint_names)
    if not np.all(lim > 0):
        raise ConfigError(f"{who}: torque limits must be > 0 (N·m) on every joint, got {lim.tolist()}")
    return lim


class IntegralBacksteppingController(StatefulController):
    """Eq. (14) with q̇_r = q̇_d − Λ1 z1 − Λ_I ξ and ξ̇ = z1 (see the module); state ξ ``(nv,)``.

    Args:
        robot: the controller's model of the arm.
        Lambda1, K1: the gains of eq. (14).
        Lambda_I: the integral gain (1/s²), symmetric positive definite.
        limits: the actuator's τ_max for anti-windup: ``"urdf"`` (effort limits), N·m (one or
            per joint), or None (integrate always).
    """

    PARAMETERS = declare(Lambda1=Kind.GAIN, K1=Kind.MASS_GAIN, Lambda_I=Kind.GAIN, limits=Kind.PER_JOINT_OR_NAME)

    def __init__(
        self,
        robot: Robot,
        Lambda1: GainLike | Gain = PAPER_LAMBDA1,
        K1: GainLike | Gain = PAPER_K1,
        *,
        Lambda_I: GainLike | Gain = 1.0,
        limits: object = None,
    ) -> None:
        self.law = BacksteppingController(robot, Lambda1, K1, form="matrix")
        self.robot, self.Lambda1, self.K1 = robot, self.law.Lambda1, self.law.K1
        self.Lambda_I = Gain.of(Lambda_I, robot.nv, "Lambda_I")
        self.limits = torque_limits(robot, limits, "IntegralBacksteppingController")
        self.state_size = robot.nv
        self._LI = gain_product(self.Lambda_I)
        self._flat = robot.nq == robot.nv

    def _z1(self, q: np.ndarray, ref: Reference) -> np.ndarray:
        return q - ref.q if self._flat else pin.difference(self.robot.model, ref.q, q)

    def initial_state(self, q, v_hat):
        return np.zeros(self.robot.nv)

    def torque_with(self, t, q, v_hat, ref, state):
        z1 = self._z1(q, ref)
        v_r = ref.v - self.law._L1x(z1) - self._LI(state)
        s = v_hat - v_r
        return self.law.model_torque(q, v_hat, v_r, ref.a) - z1 - self.law._Kx(s)

    def integrand(self, z1: np.ndarray, u: np.ndarray) -> np.ndarray:
        """ξ̇ = z1, with the joints that saturate and wind up frozen (zero)."""
        if self.limits is None:
            return z1
        frozen = (np.abs(u) >= self.limits) & (u * z1 < 0)
        return np.where(frozen, 0.0, z1)

    def state_derivative(self, t, q, v_hat, ref, state, tau):
        return self.integrand(self._z1(q, ref), self.torque_with(t, q, v_hat, ref, state))

    def state_step(self, t, q, v_hat, ref, state, tau, h):
        return state + h * self.state_derivative(t, q, v_hat, ref, state, tau)

    def start(self, h: float) -> StatefulRun:
        return _Run(self, h)

    def native_form(self) -> IntegralBacksteppingForm | None:
        """The law and the conditional integration for the compiled sample period (sampled loop;
        continuous mode integrates ξ in Python): Λ1, K1, Λ_I ``(nv, nv)``, τ_max ``(nv,)`` or None.
        None in a subclass that changes the rule. The compiled run returns ξ after its last period
        and the periods with a joint held, which :meth:`compiled_run` turns into the report."""
        methods = ("torque_with", "integrand", "state_derivative", "state_step", "start", "initial_state", "_z1")
        if changes_rule(self, IntegralBacksteppingController, *methods):
            return None
        return IntegralBacksteppingForm(
            model=self.robot.model, Lambda1=self.law._L1, K1=self.law._K, Lambda_I=self.Lambda_I.matrix,
            limits=self.limits,
        )  # fmt: skip

    def compiled_run(self, h: float, state: np.ndarray, steps: int, events: int) -> StatefulRun:
        """A run of period h (s) whose compiled form ended with ξ = ``state`` ``(nv,)`` after
        ``steps`` periods, ``events`` of them with a joint held: what :meth:`report` reads."""
        run = _Run(self, h)
        run.state, run.samples, run.frozen = np.array(state, dtype=float), int(steps), int(events)
        return run

    def describe(self) -> dict:
        return {
            **self.law.describe(),
            "controller": "IntegralBacksteppingController",
            "Lambda_I": self.Lambda_I.to_list(),
            "limits": None if self.limits is None else self.limits.tolist(),
        }

    def report(self, run: StatefulRun) -> dict | None:
        if not isinstance(run, _Run) or run.state is None:
            return None
        return {"integral": run.state.tolist(), "frozen_fraction": run.frozen / max(run.samples, 1)}


class _Run(StatefulRun):
    """Per-run form: the torque's z1 and u kept for the step (the same numbers as the rule)."""

    def __init__(self, ctrl: IntegralBacksteppingController, h: float) -> None:
        super().__init__(ctrl, h)
        self._z1 = self._u = np.zeros(ctrl.robot.nv)
        self.frozen = self.samples = 0

    def torque(self, t, q, v_hat, ref):
        ctrl: IntegralBacksteppingController = self.controller  # type: ignore[assignment]
        if self.state is None:
            self.state = np.zeros(ctrl.robot.nv)
        self._z1 = ctrl._z1(q, ref)
        self._u = ctrl.torque_with(t, q, v_hat, ref, self.state)
        return self._u

    def advance(self, t, y, ref, tau, ref_next, v_hat) -> None:
        ctrl: IntegralBacksteppingController = self.controller  # type: ignore[assignment]
        rate = ctrl.integrand(self._z1, self._u)
        self.samples += 1
        self.frozen += int(np.any(rate != self._z1))
        self.state = self.state + self.h * rate
        self.t = t + self.h


__all__ = ["IntegralBacksteppingController", "torque_limits"]
