"""The paper's linear velocity observer (eq. 15)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.linalg import expm

from armtrack.errors import ConfigError
from armtrack.gains import PAPER_LD, Gain, GainLike
from armtrack.parts.gain_ops import gain_product
from armtrack.parts.observers.base import Observer, ObserverBatch, ObserverRun
from armtrack.parts.parameters import Kind, declare
from armtrack.reference import Reference
from armtrack.robot import Robot

DISCRETIZATIONS = ("euler", "exact")


class LinearVelocityObserver(Observer):
    r"""Linear velocity observer of eq. (15).

    State: the position estimate q̂ ``(nq,)``. Its velocity estimate is its own derivative,

        q̂̇ = q̇_d + L_d (q − q̂)                                        (15)

    with ``q − q̂`` taken on the configuration manifold (``Robot.difference(q̂, q)``) and q̂
    advanced with ``Robot.integrate``. L_d is symmetric positive definite ``(nv, nv)`` (1/s).

    Discrete-time rule for the sampled loop (period h), chosen by ``discretization``:

    * ``"euler"`` (default): q̂ₖ₊₁ = q̂ₖ ⊕ h q̂̇ₖ — the forward-Euler update a digital
      implementation of (15) uses;
    * ``"exact"``: q̂ₖ₊₁ = q̂ₖ ⊕ [q_d(tₖ₊₁) ⊖ q_d(tₖ) + (I − e^{−L_d h}) (qₖ ⊖ q̂ₖ)], the exact
      solution of (15) with the tracking error q − q_d held over the period, i.e. the
      measurement moving with the reference between samples (stable for any h).
    """

    #: constructor parameters and how a file writes them (armtrack.parts.parameters)
    PARAMETERS = declare(L_d=Kind.GAIN, discretization=Kind.STR)

    def __init__(self, robot: Robot, L_d: GainLike | Gain = PAPER_LD, *, discretization: str = "euler") -> None:
        if discretization not in DISCRETIZATIONS:
            raise ConfigError(f"discretization must be one of {DISCRETIZATIONS}, got {discretization!r}")
        self.robot = robot
        self.L_d = Gain.of(L_d, robot.nv, "L_d")
        self.discretization = discretization
        self.tangent_size = robot.nv
        self._model = robot.model
        self._L = self.L_d.matrix
        self._Lx = gain_product(self.L_d)
        self._flat = robot.nq == robot.nv
        self._expm_cache: dict[float, np.ndarray] = {}

    def initial_state(self, q_hat0: np.ndarray, v_hat0: np.ndarray | None = None) -> np.ndarray:
        return self.robot.check_q(q_hat0, "q_hat0")

    def position(self, state: np.ndarray) -> np.ndarray:
        return state

    def velocity(self, t: float, q: np.ndarray, ref: Reference, state: np.ndarray) -> np.ndarray:
        if self._flat:  # q − q̂ and an elementwise L_d when diagonal: the same numbers
            return ref.v + self._Lx(q - state)
        return ref.v + self._L @ pin.difference(self._model, state, q)

    def derivative(self, t, q, ref, state, tau, *, v_hat=None):
        return self.velocity(t, q, ref, state) if v_hat is None else v_hat

    def retract(self, state: np.ndarray, delta: np.ndarray) -> np.ndarray:
        return state + delta if self._flat else pin.integrate(self._model, state, delta)

    def step(self, t, q, ref, state, tau, dt, ref_next, *, v_hat=None):
        if self.discretization == "euler":
            return pin.integrate(self._model, state, dt * self.derivative(t, q, ref, state, tau, v_hat=v_hat))
        gain = self._expm_cache.get(dt)
        if gain is None:
            gain = self._expm_cache.setdefault(dt, np.eye(self.robot.nv) - expm(-self._L * dt))
        delta = pin.difference(self._model, ref.q, ref_next.q) + gain @ pin.difference(self._model, state, q)
        return pin.integrate(self._model, state, delta)

    def describe(self) -> dict:
        return {"observer": "LinearVelocityObserver", "L_d": self.L_d.to_list(), "discretization": self.discretization}

    def native_form(self, h: float) -> dict | None:
        """Eq. (15) for the compiled sample period: rule, L_d and, for the exact rule,
        I − e^{−L_d h} ``(nv, nv)``; None in a subclass that changes the rule."""
        own = LinearVelocityObserver
        if any(getattr(type(self), f) is not getattr(own, f) for f in ("step", "velocity", "derivative", "retract")):
            return None
        exact = None
        if self.discretization == "exact":
            exact = self._expm_cache.get(h)
            if exact is None:
                exact = self._expm_cache.setdefault(h, np.eye(self.robot.nv) - expm(-self._L * h))
        return {"kind": "linear", "rule": self.discretization, "gain": self._L, "G_exact": exact, "model": self._model}

    def start(self, q_hat0, h, *, v_hat0=None) -> ObserverRun:
        """Per-run form: for nq == nv, plain sums instead of Lie-group calls (same numbers)."""
        if self.robot.nq == self.robot.nv:
            return _FlatLinearRun(self, q_hat0, h)
        return super().start(q_hat0, h, v_hat0=v_hat0)

    def start_batch(self, members, robot, q_hat0s, h) -> ObserverBatch:
        """Vectorised over runs when every member is a LinearVelocityObserver with this rule."""
        if all(isinstance(m, LinearVelocityObserver) and m.discretization == self.discretization for m in members):
            return _LinearBatch(members, robot, q_hat0s, h)
        return super().start_batch(members, robot, q_hat0s, h)


class _FlatLinearRun(ObserverRun):
    """Eq. (15) over one run for arms with nq == nv, where q ⊕ δ = q + δ and q1 ⊖ q0 = q1 − q0:
    the same numbers as :meth:`LinearVelocityObserver.velocity`/``step`` without the
    Lie-group calls (the observer's per-sample form, :meth:`LinearVelocityObserver.start`).
    ``velocity`` and ``advance`` are closures over the gain and constants; the state q̂ is
    ``self.state``."""

    needs_plant_velocity = False

    def __init__(self, observer: LinearVelocityObserver, q_hat0: np.ndarray, h: float) -> None:
        self.observer, self.h = observer, h
        self.state = observer.initial_state(q_hat0).copy()
        L_d = gain_product(observer.L_d)
        nv = observer.robot.nv
        run = self

        def velocity(t, y, ref, plant_velocity=None):
            return ref.v + L_d(y - run.state)

        if observer.discretization == "exact":
            G = (np.eye(nv) - expm(-observer.L_d.matrix * h)).dot

            def advance(t, y, ref, tau, ref_next, v_hat):
                run.state = run.state + ((ref_next.q - ref.q) + G(y - run.state))

        else:
            c_h = np.full(nv, h)

            def advance(t, y, ref, tau, ref_next, v_hat):
                run.state = run.state + c_h * v_hat

        self.velocity, self.advance = velocity, advance  # type: ignore[method-assign]

    def position(self):
        return self.state


class _LinearBatch(ObserverBatch):
    """Eq. (15) for N runs on joint coordinates ``(N, nv)``, per-run gains L_d,i."""

    needs_plant_velocity = False

    def __init__(self, members, robot: Robot, q_hat0s, h: float) -> None:
        from armtrack.parts.chart import JointChart
        from armtrack.parts.gain_ops import GainBatch

        self.chart = JointChart(robot)
        self.h = h
        self.theta_hat = self.chart.coordinates(np.array(q_hat0s, dtype=float))  # validated by the caller
        self.L_d = GainBatch([m.L_d for m in members])
        self.exact = members[0].discretization == "exact"
        if self.exact:
            cache: dict[int, np.ndarray] = {}
            for m in members:
                cache.setdefault(id(m.L_d), np.eye(robot.nv) - expm(-m.L_d.matrix * h))
            self.G = np.array([cache[id(m.L_d)] for m in members])
        self._e = None

    def velocity(self, t, Y, ref, plant_velocity=None):
        self._e = e = self.chart.wrap(Y - self.theta_hat)
        return ref.v + self.L_d(e)

    def advance(self, t, Y, ref, tau, ref_next, v_hat):
        if self.exact:  # θ̂ + [θ_d(tₖ₊₁) − θ_d(tₖ) + (I − e^{−L_d h}) (θ ⊖ θ̂)]
            d_ref = self.chart.wrap(ref_next.q - ref.q)
            self.theta_hat = self.theta_hat + (d_ref + np.einsum("nij,nj->ni", self.G, self._e))
        else:
            self.theta_hat = self.theta_hat + self.h * v_hat

    def position_error(self, theta):
        return self.chart.wrap(theta - self.theta_hat)

    def finite(self):
        return np.isfinite(self.theta_hat).all(axis=1)

    def keep(self, mask):
        self.theta_hat = self.theta_hat[mask]
        self.L_d.keep(mask)
        if self.exact:
            self.G = self.G[mask]
