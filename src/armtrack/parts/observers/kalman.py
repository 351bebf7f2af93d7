"""A steady-state Kalman filter per joint on the white-noise-acceleration model."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pinocchio as pin
from scipy.linalg import solve_discrete_are

import armtrack._validation as _validation
from armtrack.errors import ConfigError
from armtrack.parts.compiled import KalmanForm, changes_rule
from armtrack.parts.observers.backward_difference import check_period, sample_period
from armtrack.parts.observers.base import Observer, ObserverRun
from armtrack.parts.parameters import Kind, declare
from armtrack.reference import Reference
from armtrack.robot import Robot


def _per_joint(x: _validation.UserValue, nv: int, name: str) -> np.ndarray:
    """One number or one per joint, as an ``(nv,)`` vector."""
    return _validation.vector(np.full(nv, x) if np.ndim(x) == 0 else x, nv, name)


def encoder_variance(resolution: float, noise_std: float = 0.0) -> float:
    """Variance (rad²) of an encoder's reading error: quantisation Δ²/12 plus noise σ²."""
    return float(resolution) ** 2 / 12.0 + float(noise_std) ** 2


@lru_cache(maxsize=256)
def steady_state_gain(h: float, accel_density: float, measurement_variance: float) -> tuple[float, float]:
    r"""The steady-state Kalman gain (K_q, K_v) of one joint, from the discrete Riccati equation.

    Model, period h (s), x = (q, q̇):

        xₖ₊₁ = F xₖ + wₖ,  F = [[1, h], [0, 1]],  Q = cov w = q_a [[h³/3, h²/2], [h²/2, h]]
        yₖ   = [1, 0] xₖ + vₖ,  R = var v

    (Q is the exact discretisation of a continuous white acceleration of density q_a,
    rad²/s³). P solves P = F P Fᵀ − F P Hᵀ (H P Hᵀ + R)⁻¹ H P Fᵀ + Q (the prior covariance;
    scipy's DARE with A = Fᵀ, B = Hᵀ) and K = P Hᵀ / (H P Hᵀ + R). K depends on q_a/R only.
    """
    F = np.array([[1.0, h], [0.0, 1.0]])
    H = np.array([[1.0, 0.0]])
    Q = accel_density * np.array([[h**3 / 3.0, h**2 / 2.0], [h**2 / 2.0, h]])
    P = solve_discrete_are(F.T, H.T, Q, np.array([[measurement_variance]]))
    K = P @ H.T / (H @ P @ H.T + measurement_variance)
    return float(K[0, 0]), float(K[1, 0])


class KalmanVelocityObserver(Observer):
    r"""Steady-state Kalman filter per joint (white-noise-acceleration model), sampled mode.

    Per joint, with gains (K_q, K_v) from :func:`steady_state_gain` for the period
    h = 1/``rate``, prior (q⁻ₖ, v⁻ₖ) and innovation eₖ = qₖ ⊖ q⁻ₖ (rad):

        q̂ₖ = q⁻ₖ ⊕ K_q eₖ,   q̂̇ₖ = v⁻ₖ + K_v eₖ          (update; q̂̇ₖ is the estimate used)
        q⁻ₖ₊₁ = q̂ₖ ⊕ h q̂̇ₖ,  v⁻ₖ₊₁ = q̂̇ₖ                  (prediction)

    State: ``[q⁻ (nq), v⁻ (nv)]``. ``accel_density`` q_a (rad²/s³) and
    ``measurement_variance`` R (rad², e.g. :func:`encoder_variance`) are one number or one
    per joint. As h → 0 it tends to the Kalman–Bucy filter, whose error poles are
    ω (−1 ± j)/√2 with ω = (q_a / (R h))^¼ (R h: the measurement noise density); use
    ``bandwidth`` (rad/s) instead of ``accel_density`` places ω: q_a = ω⁴ R h (as
    :meth:`with_bandwidth`). A discrete-time filter: sampled mode only.
    """

    sampled_only = True
    #: constructor parameters and how a file writes them (armtrack.parts.parameters)
    PARAMETERS = declare(
        rate=Kind.NUMBER, accel_density=Kind.PER_JOINT, measurement_variance=Kind.PER_JOINT, bandwidth=Kind.NUMBER
    )

    def __init__(
        self,
        robot: Robot,
        rate: float,
        accel_density: object = None,
        measurement_variance: object = 1e-8,
        *,
        bandwidth: float | None = None,
    ) -> None:
        self.robot = robot
        self.h = sample_period(rate, "KalmanVelocityObserver")
        self.rate = 1.0 / self.h
        nv = robot.nv
        self.measurement_variance = _per_joint(measurement_variance, nv, "measurement_variance")
        if (accel_density is None) == (bandwidth is None):
            raise ConfigError(
                "KalmanVelocityObserver: give accel_density q_a (rad²/s³) or bandwidth ω (rad/s, q_a = ω⁴ R h), "
                + ("not both" if bandwidth is not None else "got neither")
            )
        if bandwidth is not None:
            _validation.real(bandwidth, "KalmanVelocityObserver: bandwidth", "> 0 rad/s", minimum=0.0)
            accel_density = float(bandwidth) ** 4 * self.measurement_variance * self.h
        self.accel_density = _per_joint(accel_density, nv, "accel_density")
        for name, value in (("accel_density", self.accel_density), ("measurement_variance", self.measurement_variance)):
            if np.any(value <= 0):
                raise ConfigError(f"KalmanVelocityObserver: {name} must be > 0 on every joint, got {value.tolist()}")
        pairs = zip(self.accel_density, self.measurement_variance, strict=True)
        gains = [steady_state_gain(self.h, float(qa), float(r)) for qa, r in pairs]
        self.K_q, self.K_v = (np.array(g) for g in zip(*gains, strict=True))
        self.tangent_size = 2 * nv
        self._model = robot.model
        self._nq = robot.nq

    @classmethod
    def with_bandwidth(
        cls, robot: Robot, rate: float, bandwidth: float, measurement_variance: object = 1e-8
    ) -> KalmanVelocityObserver:
        """The filter whose continuous-time limit has its error poles at |s| = ``bandwidth`` (rad/s):
        q_a = ω⁴ R h. The gain does not depend on R, only the reported q_a does."""
        return cls(robot, rate, measurement_variance=measurement_variance, bandwidth=bandwidth)

    def initial_state(self, q_hat0: np.ndarray, v_hat0: np.ndarray | None = None) -> np.ndarray:
        v = np.zeros(self.robot.nv) if v_hat0 is None else self.robot.check_v(v_hat0, "v_hat0")
        return np.concatenate([self.robot.check_q(q_hat0, "q_hat0"), v])

    def position(self, state: np.ndarray) -> np.ndarray:
        return state[: self._nq]

    def velocity(self, t: float, q: np.ndarray, ref: Reference, state: np.ndarray) -> np.ndarray:
        return state[self._nq :] + self.K_v * pin.difference(self._model, state[: self._nq], q)

    def derivative(self, t, q, ref, state, tau, *, v_hat=None):
        raise ConfigError(
            "KalmanVelocityObserver is a discrete-time filter: simulate it with mode='sampled' at its rate"
        )

    def retract(self, state: np.ndarray, delta: np.ndarray) -> np.ndarray:
        nv = self.robot.nv
        q_part = pin.integrate(self._model, state[: self._nq], delta[:nv])
        return np.concatenate([q_part, state[self._nq :] + delta[nv:]])

    def step(self, t, q, ref, state, tau, dt, ref_next, *, v_hat=None):
        check_period(self.h, dt, "KalmanVelocityObserver")
        e = pin.difference(self._model, state[: self._nq], q)
        q_post = pin.integrate(self._model, state[: self._nq], self.K_q * e)
        v_post = state[self._nq :] + self.K_v * e
        return np.concatenate([pin.integrate(self._model, q_post, self.h * v_post), v_post])

    def start(self, q_hat0, h, *, v_hat0=None) -> ObserverRun:
        """Per-run form: for nq == nv, plain sums instead of Lie-group calls (same numbers)."""
        check_period(self.h, h, "KalmanVelocityObserver")
        if self.robot.nq == self.robot.nv:
            return _FlatKalmanRun(self, self.initial_state(q_hat0, v_hat0))
        return super().start(q_hat0, h, v_hat0=v_hat0)

    def native_form(self, h: float | None) -> KalmanForm | None:
        """The filter for the compiled period h (its own; another h is refused as :meth:`start`
        refuses it): K_q, K_v ``(nv,)``; None in continuous time, where it has no form."""
        if h is None or changes_rule(self, KalmanVelocityObserver, "velocity", "step", "retract", "start"):
            return None
        check_period(self.h, h, "KalmanVelocityObserver")
        return KalmanForm(model=self._model, h=self.h, K_q=self.K_q, K_v=self.K_v)

    def describe(self) -> dict:
        return {
            "observer": "KalmanVelocityObserver",
            "rate": self.rate,
            "accel_density": self.accel_density.tolist(),
            "measurement_variance": self.measurement_variance.tolist(),
            "K_q": self.K_q.tolist(),
            "K_v": self.K_v.tolist(),
        }


class _FlatKalmanRun(ObserverRun):
    """:class:`KalmanVelocityObserver` over one run with nq == nv (q ⊕ δ = q + δ, q1 ⊖ q0 = q1 − q0)."""

    needs_plant_velocity = False

    def __init__(self, observer: KalmanVelocityObserver, state: np.ndarray) -> None:
        self.observer, self.h, self.state = observer, observer.h, state.copy()
        self.n = observer.robot.nq
        self.K_q, self.K_v = observer.K_q, observer.K_v

    def velocity(self, t, y, ref, plant_velocity=None):
        return self.state[self.n :] + self.K_v * (y - self.state[: self.n])

    def advance(self, t, y, ref, tau, ref_next, v_hat):
        q_prior, v_prior = self.state[: self.n], self.state[self.n :]
        e = y - q_prior
        q_post = q_prior + self.K_q * e
        v_post = v_prior + self.K_v * e
        self.state = np.concatenate([q_post + self.h * v_post, v_post])

    def position(self) -> np.ndarray:
        return self.state[: self.n]
