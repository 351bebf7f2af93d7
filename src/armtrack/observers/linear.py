"""The paper's linear velocity observer (eq. 15)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.linalg import expm

from armtrack.errors import ConfigError
from armtrack.gains import PAPER_LD, Gain, GainLike
from armtrack.observers.base import Observer
from armtrack.reference import Reference
from armtrack.robot import Robot

DISCRETIZATIONS = ("euler", "exact")


class LinearVelocityObserver(Observer):
    r"""Linear velocity observer of eq. (15).

    State: the position estimate q̂ ``(nq,)``. Its velocity estimate is its own derivative,

        q̂̇ = q̇_d + L_d (q − q̂)                                        (15)

    with ``q − q̂`` taken on the configuration manifold (``Robot.difference(q̂, q)``) and q̂
    advanced with ``Robot.integrate``. L_d is symmetric positive definite ``(nv, nv)`` (1/s).

    Discrete-time rule for the sampled loop (period h), chosen by ``discretization``:

    * ``"euler"`` (default): q̂ₖ₊₁ = q̂ₖ ⊕ h q̂̇ₖ — the forward-Euler update a digital
      implementation of (15) uses;
    * ``"exact"``: q̂ₖ₊₁ = q̂ₖ ⊕ [q_d(tₖ₊₁) ⊖ q_d(tₖ) + (I − e^{−L_d h}) (qₖ ⊖ q̂ₖ)], the exact
      solution of (15) with the tracking error q − q_d held over the period, i.e. the
      measurement moving with the reference between samples (stable for any h).
    """

    def __init__(self, robot: Robot, L_d: GainLike | Gain = PAPER_LD, *, discretization: str = "euler") -> None:
        if discretization not in DISCRETIZATIONS:
            raise ConfigError(f"discretization must be one of {DISCRETIZATIONS}, got {discretization!r}")
        self.robot = robot
        self.L_d = Gain.of(L_d, robot.nv, "L_d")
        self.discretization = discretization
        self.tangent_size = robot.nv
        self._model = robot.model
        self._L = self.L_d.matrix
        self._expm_cache: dict[float, np.ndarray] = {}

    def initial_state(self, q_hat0: np.ndarray, v_hat0: np.ndarray | None = None) -> np.ndarray:
        return self.robot.check_q(q_hat0, "q_hat0")

    def position(self, state: np.ndarray) -> np.ndarray:
        return state

    def velocity(self, t: float, q: np.ndarray, ref: Reference, state: np.ndarray) -> np.ndarray:
        return ref.v + self._L @ pin.difference(self._model, state, q)

    def derivative(self, t, q, ref, state, tau, *, v_hat=None):
        return self.velocity(t, q, ref, state) if v_hat is None else v_hat

    def retract(self, state: np.ndarray, delta: np.ndarray) -> np.ndarray:
        return pin.integrate(self._model, state, delta)

    def step(self, t, q, ref, state, tau, dt, ref_next, *, v_hat=None):
        if self.discretization == "euler":
            return pin.integrate(self._model, state, dt * self.derivative(t, q, ref, state, tau, v_hat=v_hat))
        gain = self._expm_cache.get(dt)
        if gain is None:
            gain = self._expm_cache.setdefault(dt, np.eye(self.robot.nv) - expm(-self._L * dt))
        delta = pin.difference(self._model, ref.q, ref_next.q) + gain @ pin.difference(self._model, state, q)
        return pin.integrate(self._model, state, delta)

    def describe(self) -> dict:
        return {"observer": "LinearVelocityObserver", "L_d": self.L_d.to_list(), "discretization": self.discretization}
