"""The plant's own joint velocity: not realisable from positions, the yardstick of a comparison."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from armtrack.errors import ConfigError
from armtrack.parts.compiled import TrueVelocityForm, changes_rule
from armtrack.parts.observers.base import Observer
from armtrack.parts.parameters import declare
from armtrack.reference import Reference
from armtrack.robot import Robot


class TrueVelocity(Observer):
    r"""A velocity "source" that reads the plant's q̇ exactly: q̂̇ = q̇ ``(nv,)`` (rad/s).

    It sets :attr:`Observer.needs_plant_velocity`, so the closed loop passes the plant's
    velocity to :meth:`velocity` as ``plant_velocity``; a loop that does not is refused with
    :class:`ConfigError`. Its state, a position q̂ ``(nq,)`` started at q̂(0), only
    integrates the estimate (so q̂ = q when q̂(0) = q(0)); the controller never uses it.
    With the plant's velocity, eq. (14) is the state-feedback backstepping law the observer
    design replaces: the best any velocity source can do, used as the yardstick.
    """

    needs_plant_velocity = True

    #: constructor parameters and how a file writes them (armtrack.parts.parameters)
    PARAMETERS = declare()

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        self.tangent_size = robot.nv
        self._model = robot.model

    def initial_state(self, q_hat0: np.ndarray, v_hat0: np.ndarray | None = None) -> np.ndarray:
        return self.robot.check_q(q_hat0, "q_hat0")

    def position(self, state: np.ndarray) -> np.ndarray:
        return state

    def velocity(self, t, q, ref: Reference, state, *, plant_velocity: np.ndarray | None = None) -> np.ndarray:
        if plant_velocity is None:
            raise ConfigError(
                "TrueVelocity reads the plant's joint velocity, but this loop did not pass it "
                "(plant_velocity=None); use armtrack.simulate, which does"
            )
        return np.array(plant_velocity, dtype=float, copy=True)

    def derivative(self, t, q, ref, state, tau, *, v_hat=None):
        if v_hat is None:
            raise ConfigError("TrueVelocity.derivative needs v_hat, the plant velocity the loop passed to velocity()")
        return v_hat

    def retract(self, state: np.ndarray, delta: np.ndarray) -> np.ndarray:
        return pin.integrate(self._model, state, delta)

    def step(self, t, q, ref, state, tau, dt, ref_next, *, v_hat=None):
        return pin.integrate(self._model, state, dt * self.derivative(t, q, ref, state, tau, v_hat=v_hat))

    def native_form(self, h: float | None) -> TrueVelocityForm | None:
        """The plant's q̇ for the compiled period (or continuous time)."""
        if changes_rule(self, TrueVelocity, "velocity", "step", "derivative", "retract", "start"):
            return None
        return TrueVelocityForm(model=self._model)

    def describe(self) -> dict:
        return {"observer": "TrueVelocity"}
