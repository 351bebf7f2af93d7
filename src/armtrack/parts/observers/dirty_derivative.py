"""A filtered finite difference ("dirty derivative"): the usual baseline without a model."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from armtrack.gains import Gain, GainLike
from armtrack.parts.compiled import DirtyDerivativeForm, changes_rule
from armtrack.parts.observers.base import Observer
from armtrack.parts.parameters import Kind, declare
from armtrack.reference import Reference
from armtrack.robot import Robot


class DirtyDerivativeObserver(Observer):
    r"""First-order filtered derivative of the measured position, per joint.

        d/dt w = q̂̇,   q̂̇ = B (q − w)            (transfer function q̂̇/q̇ = B/(s + B) per joint)

    State: the filter's configuration w ``(nq,)``; B (1/s) is the filter bandwidth,
    symmetric positive definite ``(nv, nv)``. It is eq. (15) without the feed-forward q̇_d:
    it needs no reference and no model, and lags the true velocity by about 1/B.
    Sampled rule: forward Euler, wₖ₊₁ = wₖ ⊕ h q̂̇ₖ.
    """

    #: constructor parameters and how a file writes them (armtrack.parts.parameters)
    PARAMETERS = declare(bandwidth=Kind.GAIN)

    def __init__(self, robot: Robot, bandwidth: GainLike | Gain = 50.0) -> None:
        self.robot = robot
        self.bandwidth = Gain.of(bandwidth, robot.nv, "bandwidth")
        self.tangent_size = robot.nv
        self._model = robot.model
        self._B = self.bandwidth.matrix

    def initial_state(self, q_hat0: np.ndarray, v_hat0: np.ndarray | None = None) -> np.ndarray:
        return self.robot.check_q(q_hat0, "q_hat0")

    def position(self, state: np.ndarray) -> np.ndarray:
        return state

    def velocity(self, t: float, q: np.ndarray, ref: Reference, state: np.ndarray) -> np.ndarray:
        return self._B @ pin.difference(self._model, state, q)

    def derivative(self, t, q, ref, state, tau, *, v_hat=None):
        return self.velocity(t, q, ref, state) if v_hat is None else v_hat

    def retract(self, state: np.ndarray, delta: np.ndarray) -> np.ndarray:
        return pin.integrate(self._model, state, delta)

    def step(self, t, q, ref, state, tau, dt, ref_next, *, v_hat=None):
        return pin.integrate(self._model, state, dt * self.derivative(t, q, ref, state, tau, v_hat=v_hat))

    def native_form(self, h: float | None) -> DirtyDerivativeForm | None:
        """The filter for the compiled period (or continuous time): bandwidth B ``(nv, nv)``."""
        if changes_rule(self, DirtyDerivativeObserver, "velocity", "step", "derivative", "retract", "start"):
            return None
        return DirtyDerivativeForm(model=self._model, bandwidth=self._B)

    def describe(self) -> dict:
        return {"observer": "DirtyDerivativeObserver", "bandwidth": self.bandwidth.to_list()}
