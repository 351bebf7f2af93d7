"""A model-based (Luenberger-type) velocity observer, for comparison with eq. (15)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from armtrack.gains import Gain, GainLike
from armtrack.parts.compiled import ModelBasedForm, changes_rule
from armtrack.parts.observers.base import Observer
from armtrack.parts.parameters import Kind, declare
from armtrack.reference import Reference
from armtrack.robot import Robot


class ModelBasedObserver(Observer):
    r"""Observer that copies the robot's dynamics and corrects with the position error.

    With e = q − q̂ (on the configuration manifold):

        d/dt q̂ = v̂ + L_p e
        d/dt v̂ = M(q)⁻¹ (τ − C(q, v̂) v̂ − G(q)) + L_v e      (forward dynamics by ABA)
        q̂̇      = v̂ + L_p e                                   (the estimate used by the controller)

    State: ``[q̂ (nq), v̂ (nv)]``. L_p (1/s) and L_v (1/s²) are symmetric positive definite
    ``(nv, nv)``; the linearised error dynamics are ë + L_p ė + L_v e = 0, so L_p = 2ω I,
    L_v = ω² I places both poles at −ω. Unlike eq. (15) it needs the applied torque τ and the
    model, not the reference. Sampled rule: forward Euler of both equations.
    """

    #: constructor parameters and how a file writes them (armtrack.parts.parameters)
    PARAMETERS = declare(L_p=Kind.GAIN, L_v=Kind.GAIN)

    def __init__(self, robot: Robot, L_p: GainLike | Gain = 60.0, L_v: GainLike | Gain = 900.0) -> None:
        self.robot = robot
        self.L_p = Gain.of(L_p, robot.nv, "L_p")
        self.L_v = Gain.of(L_v, robot.nv, "L_v")
        self.tangent_size = 2 * robot.nv
        self._model = robot.model
        self._data = robot.model.createData()
        self._nq = robot.nq

    def initial_state(self, q_hat0: np.ndarray, v_hat0: np.ndarray | None = None) -> np.ndarray:
        v = np.zeros(self.robot.nv) if v_hat0 is None else self.robot.check_v(v_hat0, "v_hat0")
        return np.concatenate([self.robot.check_q(q_hat0, "q_hat0"), v])

    def position(self, state: np.ndarray) -> np.ndarray:
        return state[: self._nq]

    def velocity(self, t: float, q: np.ndarray, ref: Reference, state: np.ndarray) -> np.ndarray:
        e = pin.difference(self._model, state[: self._nq], q)
        return state[self._nq :] + self.L_p.matrix @ e

    def derivative(self, t, q, ref, state, tau, *, v_hat=None):  # its derivative is not q̂̇: v_hat unused
        q_hat, v_hat = state[: self._nq], state[self._nq :]
        e = pin.difference(self._model, q_hat, q)
        a = pin.aba(self._model, self._data, q, v_hat, tau)
        return np.concatenate([v_hat + self.L_p.matrix @ e, a + self.L_v.matrix @ e])

    def retract(self, state: np.ndarray, delta: np.ndarray) -> np.ndarray:
        nv = self.robot.nv
        q_hat = pin.integrate(self._model, state[: self._nq], delta[:nv])
        return np.concatenate([q_hat, state[self._nq :] + delta[nv:]])

    def step(self, t, q, ref, state, tau, dt, ref_next, *, v_hat=None):
        return self.retract(state, dt * self.derivative(t, q, ref, state, tau))

    def native_form(self, h: float | None) -> ModelBasedForm | None:
        """The observer for the compiled period (or continuous time): L_p, L_v ``(nv, nv)``."""
        if changes_rule(self, ModelBasedObserver, "velocity", "step", "derivative", "retract", "start"):
            return None
        return ModelBasedForm(model=self._model, L_p=self.L_p.matrix, L_v=self.L_v.matrix)

    def describe(self) -> dict:
        return {"observer": "ModelBasedObserver", "L_p": self.L_p.to_list(), "L_v": self.L_v.to_list()}
