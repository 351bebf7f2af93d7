"""Slotine and Li's passivity-based tracking law, fed with a velocity estimate."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from armtrack.gains import PAPER_K1, PAPER_LAMBDA1, Gain, GainLike
from armtrack.parts.compiled import SlotineLiForm, changes_rule
from armtrack.parts.controllers.base import Controller
from armtrack.parts.parameters import Kind, declare
from armtrack.reference import Reference
from armtrack.robot import Robot


class SlotineLiController(Controller):
    r"""Slotine–Li (1987) passivity-based law, with q̂̇ in place of q̇ wherever q̇ appears:

        z1   = q − q_d,   q̇_r = q̇_d − Λ z1,   s = q̂̇ − q̇_r
        q̈_r  = q̈_d − Λ (q̂̇ − q̇_d)
        τ    = M(q) q̈_r + C(q, q̂̇) q̇_r + G(q) − K_D s

    Shapes: q ``(nq,)``; z1, q̇_r, s, τ ``(nv,)``. Λ (1/s) and K_D (N·m·s/rad) are symmetric
    positive definite ``(nv, nv)``. With q̂̇ = q̇ the closed loop is M ṡ + (C + K_D) s = 0 and
    z1 is s filtered by ż1 + Λ z1 = s. The model part M a + C(q, q̂̇) b + G is one RNEA
    call only when a and b share the velocity, so it is computed from M, C and G (CRBA,
    Pinocchio's Christoffel C, generalised gravity). Compare eq. (14): the same q̇_r, but the
    feed-forward acts on q̈_r instead of q̈_d, and there is no −z1 term.
    """

    #: constructor parameters and how a file writes them (armtrack.parts.parameters)
    PARAMETERS = declare(Lambda=Kind.GAIN, K_D=Kind.GAIN)

    def __init__(self, robot: Robot, Lambda: GainLike | Gain = PAPER_LAMBDA1, K_D: GainLike | Gain = PAPER_K1) -> None:
        self.robot = robot
        self.Lambda = Gain.of(Lambda, robot.nv, "Lambda")
        self.K_D = Gain.of(K_D, robot.nv, "K_D")
        self._model = robot.model
        self._data = robot.model.createData()
        self._L, self._K = self.Lambda.matrix, self.K_D.matrix

    def torque(self, t: float, q: np.ndarray, v_hat: np.ndarray, ref: Reference) -> np.ndarray:
        model, data = self._model, self._data
        z1 = pin.difference(model, ref.q, q)
        v_r = ref.v - self._L @ z1
        a_r = ref.a - self._L @ (v_hat - ref.v)
        s = v_hat - v_r
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        C = pin.computeCoriolisMatrix(model, data, q, v_hat)
        G = pin.computeGeneralizedGravity(model, data, q)
        return M @ a_r + C @ v_r + G - self._K @ s

    def native_form(self) -> SlotineLiForm | None:
        """The law for the compiled sample period: Λ, K_D ``(nv, nv)`` and the model."""
        if changes_rule(self, SlotineLiController, "torque", "start"):
            return None
        return SlotineLiForm(model=self._model, Lambda=self._L, K_D=self._K)

    def describe(self) -> dict:
        return {"controller": "SlotineLiController", "Lambda": self.Lambda.to_list(), "K_D": self.K_D.to_list()}
