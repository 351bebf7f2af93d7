"""The paper's backstepping tracking controller (eqs. 7–14)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from armtrack.controllers.base import Controller
from armtrack.gains import PAPER_K1, PAPER_LAMBDA1, Gain, GainLike
from armtrack.reference import Reference
from armtrack.robot import Robot


class BacksteppingController(Controller):
    r"""Backstepping tracking law of eq. (14), fed with the observer's velocity estimate.

        z1  = q − q_d                                                   (7)
        q̇_r = q̇_d − Λ1 z1                                               (11)
        τ   = M(q) q̈_d + C(q, q̂̇) q̇_r − z1 − K1 (q̂̇ − q̇_r) + G(q)          (14)

    exactly as written in the paper: the feed-forward term is M(q) q̈_d (not M(q) q̈_r).
    Shapes: q ``(nq,)``, z1, q̇_r, q̂̇, τ ``(nv,)``; Λ1 (1/s) and K1 (N·m·s/rad) are symmetric
    positive-definite ``(nv, nv)``. ``z1`` is taken on the configuration manifold
    (``Robot.difference(q_d, q)``).

    The model terms M, C, G come from Pinocchio's CRBA, ``computeCoriolisMatrix`` and
    generalised gravity (the matrix form).
    """

    def __init__(self, robot: Robot, Lambda1: GainLike | Gain = PAPER_LAMBDA1, K1: GainLike | Gain = PAPER_K1) -> None:
        self.robot = robot
        self.Lambda1 = Gain.of(Lambda1, robot.nv, "Lambda1")
        self.K1 = Gain.of(K1, robot.nv, "K1")
        self._model = robot.model
        self._data = robot.model.createData()
        self._L1 = self.Lambda1.matrix
        self._K = self.K1.matrix

    def torque(self, t: float, q: np.ndarray, v_hat: np.ndarray, ref: Reference) -> np.ndarray:
        model, data = self._model, self._data
        z1 = pin.difference(model, ref.q, q)
        v_r = ref.v - self._L1 @ z1
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        C = pin.computeCoriolisMatrix(model, data, q, v_hat)
        G = pin.computeGeneralizedGravity(model, data, q)
        return M @ ref.a + C @ v_r - z1 - self._K @ (v_hat - v_r) + G

    def describe(self) -> dict:
        return {
            "controller": "BacksteppingController",
            "Lambda1": self.Lambda1.to_list(),
            "K1": self.K1.to_list(),
        }
