"""The backward difference of the encoder, (qₖ − qₖ₋₁)/h, with no filter at all."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

import armtrack._validation as _validation
from armtrack.errors import ConfigError
from armtrack.parts.compiled import BackwardDifferenceForm, changes_rule
from armtrack.parts.observers.base import Observer, ObserverRun
from armtrack.parts.parameters import Kind, declare
from armtrack.reference import Reference
from armtrack.robot import Robot


def sample_period(rate: object, who: str) -> float:
    """The period h = 1/rate (s) of a discrete-time observer designed for ``rate`` (Hz)."""
    return 1.0 / _validation.real(rate, f"{who}: rate", "a positive sampling frequency in Hz", minimum=0.0)


def check_period(h: float, dt: float, who: str) -> None:
    """A discrete-time observer runs only at the period it was designed for."""
    if abs(dt - h) > 1e-9 * h:
        raise ConfigError(
            f"{who} was built for the period h = {h:g} s (rate {1 / h:g} Hz) but the loop steps it by "
            f"{dt:g} s; build it with rate = the simulation's rate"
        )


class BackwardDifferenceObserver(Observer):
    r"""The velocity estimate a naive digital implementation uses: the last two samples,

        q̂̇ₖ = (qₖ ⊖ qₖ₋₁) / h                           (rad/s, ``(nv,)``)

    with ⊖ the configuration-manifold difference and h = 1/``rate`` the sample period (s).
    State: the previous sample qₖ₋₁ ``(nq,)``, which starts at q̂(0) (so q̂̇₀ = 0 when
    q̂(0) = q(0)). No model, no reference, no tuning: its bandwidth is the Nyquist rate, and
    an encoder step δ becomes a velocity spike δ/h. Sampled mode only: in continuous time
    there is no previous sample (``derivative`` refuses).
    """

    sampled_only = True
    #: constructor parameters and how a file writes them (armtrack.parts.parameters)
    PARAMETERS = declare(rate=Kind.NUMBER)

    def __init__(self, robot: Robot, rate: float) -> None:
        self.robot = robot
        self.h = sample_period(rate, "BackwardDifferenceObserver")
        self.rate = 1.0 / self.h
        self.tangent_size = robot.nv
        self._model = robot.model

    def initial_state(self, q_hat0: np.ndarray, v_hat0: np.ndarray | None = None) -> np.ndarray:
        return self.robot.check_q(q_hat0, "q_hat0")

    def position(self, state: np.ndarray) -> np.ndarray:
        return state

    def velocity(self, t: float, q: np.ndarray, ref: Reference, state: np.ndarray) -> np.ndarray:
        return pin.difference(self._model, state, q) / self.h

    def derivative(self, t, q, ref, state, tau, *, v_hat=None):
        raise ConfigError(
            "BackwardDifferenceObserver is a sampled-data filter (it needs the previous sample): "
            "simulate it with mode='sampled' at its rate"
        )

    def retract(self, state: np.ndarray, delta: np.ndarray) -> np.ndarray:
        return pin.integrate(self._model, state, delta)

    def step(self, t, q, ref, state, tau, dt, ref_next, *, v_hat=None):
        check_period(self.h, dt, "BackwardDifferenceObserver")
        return np.array(q, dtype=float, copy=True)

    def start(self, q_hat0, h, *, v_hat0=None) -> ObserverRun:
        """Per-run form: for nq == nv, plain differences instead of Lie-group calls (same numbers)."""
        check_period(self.h, h, "BackwardDifferenceObserver")
        if self.robot.nq == self.robot.nv:
            return _FlatBackwardDifferenceRun(self, self.initial_state(q_hat0))
        return super().start(q_hat0, h, v_hat0=v_hat0)

    def native_form(self, h: float | None) -> BackwardDifferenceForm | None:
        """The difference for the compiled period h (its own; another h is refused as
        :meth:`start` refuses it); None in continuous time, where it has no form."""
        if h is None or changes_rule(self, BackwardDifferenceObserver, "velocity", "step", "start"):
            return None
        check_period(self.h, h, "BackwardDifferenceObserver")
        return BackwardDifferenceForm(model=self._model, h=self.h)

    def describe(self) -> dict:
        return {"observer": "BackwardDifferenceObserver", "rate": self.rate}


class _FlatBackwardDifferenceRun(ObserverRun):
    """:class:`BackwardDifferenceObserver` over one run with nq == nv (q1 ⊖ q0 = q1 − q0)."""

    needs_plant_velocity = False

    def __init__(self, observer: BackwardDifferenceObserver, state: np.ndarray) -> None:
        self.observer, self.h, self.state = observer, observer.h, state.copy()

    def velocity(self, t, y, ref, plant_velocity=None):
        return (y - self.state) / self.h

    def advance(self, t, y, ref, tau, ref_next, v_hat):
        self.state = np.array(y, dtype=float, copy=True)

    def position(self) -> np.ndarray:
        return self.state
