"""Computed-torque (inverse-dynamics) PD control, the textbook baseline."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from armtrack.gains import Gain, GainLike
from armtrack.parts.compiled import ComputedTorqueForm, PDGravityForm, changes_rule
from armtrack.parts.controllers.base import Controller
from armtrack.parts.parameters import Kind, declare
from armtrack.reference import Reference
from armtrack.robot import Robot


class _PDController(Controller):
    """Shared by the two PD laws: gains K_p, K_d (SPD ``(nv, nv)``), the model and its data."""

    #: constructor parameters and how a file writes them (armtrack.parts.parameters)
    PARAMETERS = declare(K_p=Kind.GAIN, K_d=Kind.GAIN)

    def __init__(self, robot: Robot, K_p: GainLike | Gain = 100.0, K_d: GainLike | Gain = 20.0) -> None:
        self.robot = robot
        self.K_p = Gain.of(K_p, robot.nv, "K_p")
        self.K_d = Gain.of(K_d, robot.nv, "K_d")
        self._model = robot.model
        self._data = robot.model.createData()

    def describe(self) -> dict:
        return {"controller": type(self).__name__, "K_p": self.K_p.to_list(), "K_d": self.K_d.to_list()}


class ComputedTorqueController(_PDController):
    r"""Feedback linearisation with a PD outer loop, fed with the velocity estimate:

        τ = M(q) (q̈_d − K_d (q̂̇ − q̇_d) − K_p z1) + C(q, q̂̇) q̂̇ + G(q),   z1 = q − q_d

    computed as one RNEA call, ``rnea(q, q̂̇, q̈_d − K_d(q̂̇ − q̇_d) − K_p z1)``. With the true
    velocity the error obeys z̈1 + K_d ż1 + K_p z1 = 0; K_p (1/s²) and K_d (1/s) are symmetric
    positive definite ``(nv, nv)``; K_p = ω² I, K_d = 2ω I is critically damped at −ω.
    """

    def torque(self, t: float, q: np.ndarray, v_hat: np.ndarray, ref: Reference) -> np.ndarray:
        z1 = pin.difference(self._model, ref.q, q)
        a_cmd = ref.a - self.K_d.matrix @ (v_hat - ref.v) - self.K_p.matrix @ z1
        return pin.rnea(self._model, self._data, q, v_hat, a_cmd).copy()

    def native_form(self) -> ComputedTorqueForm | None:
        """The law for the compiled sample period: K_p, K_d ``(nv, nv)`` and the model."""
        if changes_rule(self, ComputedTorqueController, "torque", "start"):
            return None
        return ComputedTorqueForm(model=self._model, K_p=self.K_p.matrix, K_d=self.K_d.matrix)


class PDGravityController(_PDController):
    r"""PD control with gravity compensation and velocity feed-forward:

        τ = −K_p z1 − K_d (q̂̇ − q̇_d) + G(q)

    K_p (N·m/rad) and K_d (N·m·s/rad) symmetric positive definite ``(nv, nv)``. It tracks
    only approximately (no inertia or Coriolis feed-forward); it is the controller most
    industrial arms start from.
    """

    def torque(self, t: float, q: np.ndarray, v_hat: np.ndarray, ref: Reference) -> np.ndarray:
        z1 = pin.difference(self._model, ref.q, q)
        G = pin.computeGeneralizedGravity(self._model, self._data, q)
        return G - self.K_p.matrix @ z1 - self.K_d.matrix @ (v_hat - ref.v)

    def native_form(self) -> PDGravityForm | None:
        """The law for the compiled sample period: K_p, K_d ``(nv, nv)`` and the model."""
        if changes_rule(self, PDGravityController, "torque", "start"):
            return None
        return PDGravityForm(model=self._model, K_p=self.K_p.matrix, K_d=self.K_d.matrix)
