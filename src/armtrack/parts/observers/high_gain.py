"""Khalil's high-gain observer: a model-free second-order observer with gains 1/ε, 1/ε²."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.linalg import expm

import armtrack._validation as _validation
from armtrack.errors import ConfigError
from armtrack.parts.compiled import HighGainForm, changes_rule
from armtrack.parts.observers.base import Observer, ObserverRun
from armtrack.parts.parameters import Kind, declare
from armtrack.reference import Reference
from armtrack.robot import Robot


class HighGainObserver(Observer):
    r"""High-gain observer per joint, with e = q ⊖ x̂₁ (rad):

        d/dt x̂₁ = x̂₂ + (α₁/ε) e,   d/dt x̂₂ = (α₂/ε²) e,   q̂̇ = x̂₂

    State: ``[x̂₁ (nq), x̂₂ (nv)]``; α₁, α₂ > 0 (s² + α₁ s + α₂ Hurwitz), ε > 0 (s). The
    estimation error ẽ = (q ⊖ x̂₁, q̇ − x̂₂) obeys ε-scaled linear dynamics driven by q̈,

        d/dt ẽ₁ = ẽ₂ − (α₁/ε) ẽ₁,   d/dt ẽ₂ = q̈ − (α₂/ε²) ẽ₁,

    with poles at the roots of s² + α₁ s / ε + α₂ / ε² (α = (2, 1): a double pole at −1/ε,
    bandwidth 1/ε); for constant q̈ = a the error settles at ẽ₁ = a ε²/α₂, ẽ₂ = a ε α₁/α₂.
    The price is peaking: an initial error ẽ₁(0) produces an estimate of order ẽ₁(0)/ε, so
    the scheme saturates the control (Khalil): pair it with torque limits.

    Sampled rule: the exact solution of the observer over one period with the measurement
    held (zero-order hold), [x̂₁ ⊖ qₖ, x̂₂]ₖ₊₁ = e^{A h} [x̂₁ ⊖ qₖ, x̂₂]ₖ with
    A = [[−α₁/ε, 1], [−α₂/ε², 0]] per joint: stable at any period.
    """

    #: constructor parameters and how a file writes them (armtrack.parts.parameters)
    PARAMETERS = declare(epsilon=Kind.NUMBER, alpha=Kind.NUMBERS)

    def __init__(self, robot: Robot, epsilon: float = 1.0 / 30.0, alpha: tuple[float, float] = (2.0, 1.0)) -> None:
        _validation.real(epsilon, "HighGainObserver: epsilon", "a positive time in s", minimum=0.0)
        try:
            a1, a2 = (float(a) for a in alpha)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"HighGainObserver: alpha must be two numbers (α₁, α₂), got {alpha!r}") from exc
        if not (a1 > 0 and a2 > 0):
            raise ConfigError(
                f"HighGainObserver: s² + α₁ s + α₂ must be Hurwitz, i.e. α₁ > 0 and α₂ > 0; got α = ({a1:g}, {a2:g})"
            )
        self.robot = robot
        self.epsilon = float(epsilon)
        self.alpha = (a1, a2)
        self.tangent_size = 2 * robot.nv
        self._model = robot.model
        self._nq = robot.nq
        self._g1, self._g2 = a1 / self.epsilon, a2 / self.epsilon**2
        self._phi: dict[float, np.ndarray] = {}

    def initial_state(self, q_hat0: np.ndarray, v_hat0: np.ndarray | None = None) -> np.ndarray:
        v = np.zeros(self.robot.nv) if v_hat0 is None else self.robot.check_v(v_hat0, "v_hat0")
        return np.concatenate([self.robot.check_q(q_hat0, "q_hat0"), v])

    def position(self, state: np.ndarray) -> np.ndarray:
        return state[: self._nq]

    def velocity(self, t: float, q: np.ndarray, ref: Reference, state: np.ndarray) -> np.ndarray:
        return state[self._nq :].copy()

    def derivative(self, t, q, ref, state, tau, *, v_hat=None):
        e = pin.difference(self._model, state[: self._nq], q)
        return np.concatenate([state[self._nq :] + self._g1 * e, self._g2 * e])

    def retract(self, state: np.ndarray, delta: np.ndarray) -> np.ndarray:
        nv = self.robot.nv
        q_part = pin.integrate(self._model, state[: self._nq], delta[:nv])
        return np.concatenate([q_part, state[self._nq :] + delta[nv:]])

    def transition(self, dt: float) -> np.ndarray:
        """e^{A dt} ``(2, 2)``, A = [[−α₁/ε, 1], [−α₂/ε², 0]] (the per-joint sampled map)."""
        phi = self._phi.get(dt)
        if phi is None:
            phi = self._phi.setdefault(dt, expm(np.array([[-self._g1, 1.0], [-self._g2, 0.0]]) * dt))
        return phi

    def step(self, t, q, ref, state, tau, dt, ref_next, *, v_hat=None):
        phi = self.transition(dt)
        d = pin.difference(self._model, q, state[: self._nq])  # x̂₁ ⊖ q
        v = state[self._nq :]
        d_next = phi[0, 0] * d + phi[0, 1] * v
        v_next = phi[1, 0] * d + phi[1, 1] * v
        return np.concatenate([pin.integrate(self._model, q, d_next), v_next])

    def start(self, q_hat0, h, *, v_hat0=None) -> ObserverRun:
        """Per-run form: for nq == nv, plain sums instead of Lie-group calls (same numbers)."""
        if self.robot.nq == self.robot.nv:
            return _FlatHighGainRun(self, self.initial_state(q_hat0, v_hat0), h)
        return super().start(q_hat0, h, v_hat0=v_hat0)

    def native_form(self, h: float | None) -> HighGainForm | None:
        """The observer for the compiled period h (its :meth:`transition`) or continuous time (ε, α)."""
        if changes_rule(self, HighGainObserver, "velocity", "step", "derivative", "retract", "start", "transition"):
            return None
        phi = None if h is None else self.transition(h)
        return HighGainForm(model=self._model, epsilon=self.epsilon, alpha=np.array(self.alpha), transition=phi)

    def describe(self) -> dict:
        return {"observer": "HighGainObserver", "epsilon": self.epsilon, "alpha": list(self.alpha)}


class _FlatHighGainRun(ObserverRun):
    """:class:`HighGainObserver` over one run with nq == nv (q ⊕ δ = q + δ, q1 ⊖ q0 = q1 − q0)."""

    needs_plant_velocity = False

    def __init__(self, observer: HighGainObserver, state: np.ndarray, h: float) -> None:
        self.observer, self.h, self.state = observer, h, state.copy()
        self.n = observer.robot.nq
        self.phi = observer.transition(h)

    def velocity(self, t, y, ref, plant_velocity=None):
        return self.state[self.n :].copy()

    def advance(self, t, y, ref, tau, ref_next, v_hat):
        phi = self.phi
        d, v = self.state[: self.n] - y, self.state[self.n :]
        self.state = np.concatenate([y + (phi[0, 0] * d + phi[0, 1] * v), phi[1, 0] * d + phi[1, 1] * v])

    def position(self) -> np.ndarray:
        return self.state[: self.n]
