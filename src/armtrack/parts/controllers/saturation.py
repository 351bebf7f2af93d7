"""Actuator limits as a controller wrapper (deprecated: use the actuator stage,
``simulate(..., actuator=armtrack.parts.actuators.actuator.Actuator(limits=...))``, which also counts how
often the saturation is active and models rate limits and delay)."""

from __future__ import annotations

import numpy as np

import armtrack._validation as _validation
from armtrack.errors import ConfigError
from armtrack.parts.compiled import PLAIN_LAWS, TorqueLimitedForm, changes_rule
from armtrack.parts.controllers.base import Controller
from armtrack.reference import Reference


class TorqueLimited(Controller):
    """Wraps a controller and clips its output: τ_j ← clip(τ_j, −τ_max,j, τ_max,j).

    ``limits`` (N·m, shape ``(nv,)``) defaults to the URDF's effort limits of the wrapped
    controller's robot. The wrapped controller is unaware of the clipping (no anti-windup),
    as on a real drive that saturates.

    Deprecated: kept for existing code; prefer :class:`armtrack.parts.actuators.actuator.Actuator`, a stage
    of the loop (the same clipping; ``result.info["actuator"]`` records the saturation).
    """

    def __init__(self, controller: Controller, limits: _validation.UserValue = None) -> None:
        robot = getattr(controller, "robot", None)
        if limits is None:
            if robot is None:
                raise ConfigError("TorqueLimited needs limits= when the controller has no .robot")
            limits = robot.effort_limits
        n = robot.nv if robot is not None else int(np.size(limits))
        lim = _validation.vector(limits, n, "torque limits")
        if np.any(lim <= 0):
            raise ConfigError(
                f"torque limits must be positive, got {lim.tolist()}; a URDF effort limit of 0 means "
                "'unset' in many files: pass limits= explicitly"
            )
        self.controller = controller
        self.robot = robot
        self.limits = lim

    def torque(self, t: float, q: np.ndarray, v_hat: np.ndarray, ref: Reference) -> np.ndarray:
        return np.clip(self.controller.torque(t, q, v_hat, ref), -self.limits, self.limits)

    def native_form(self) -> TorqueLimitedForm | None:
        """The wrapped law's compiled form behind the limits, or None when it has none."""
        inner = self.controller.native_form()
        if not isinstance(inner, PLAIN_LAWS):
            return None  # a wrapper, or a law with a state of its own (compensation), stays in Python
        if changes_rule(self, TorqueLimited, "torque", "start"):
            return None
        return TorqueLimitedForm(controller=inner, limits=self.limits)

    def describe(self) -> dict:
        return {**self.controller.describe(), "torque_limits": self.limits.tolist()}
