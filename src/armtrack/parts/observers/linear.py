"""The paper's linear velocity observer (eq. 15)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from scipy.linalg import expm

from armtrack.errors import ConfigError
from armtrack.gains import PAPER_LD, Gain, GainLike
from armtrack.parts.compiled import LinearObserverForm, changes_rule
from armtrack.parts.gain_ops import gain_product
from armtrack.parts.observers.base import Observer, ObserverBatch, ObserverRun
from armtrack.parts.parameters import Kind, declare
from armtrack.reference import Reference
from armtrack.robot import Robot

DISCRETIZATIONS = ("euler", "exact")
#: the methods whose replacement in a subclass changes the observer's rule (no compiled form then)
_RULE = ("velocity", "step", "derivative", "retract", "start", "start_batch")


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

    def native_form(self, h: float | None) -> LinearObserverForm | None:
        """Eq. (15) for the compiled period h (s; None: continuous time): L_d, the rule and,
        for the exact rule at a period, I − e^{−L_d h} ``(nv, nv)``; None in a subclass that
        changes the rule."""
        if changes_rule(self, LinearVelocityObserver, *_RULE):
            return None
        exact = None
        if self.discretization == "exact" and h is not None:
            exact = self._expm_cache.get(h)
            if exact is None:
                exact = self._expm_cache.setdefault(h, np.eye(self.robot.nv) - expm(-self._L * h))
        return LinearObserverForm(model=self._model, L_d=self._L, discretization=self.discretization, exact_gain=exact)

    def start(self, q_hat0, h, *, v_hat0=None) -> ObserverRun:
        """Per-run form: for nq == nv, the coordinate form of eq. (15) (plain sums instead of
        Lie-group calls, the same numbers as :meth:`velocity` and :meth:`step`)."""
        if self.robot.nq == self.robot.nv:
            return _FlatLinearRun(self, q_hat0, h)
        return super().start(q_hat0, h, v_hat0=v_hat0)

    def start_batch(self, members, robot, q_hat0s, h) -> ObserverBatch:
        """Vectorised over runs when every member is a LinearVelocityObserver with this rule."""
        if all(isinstance(m, LinearVelocityObserver) and m.discretization == self.discretization for m in members):
            return _LinearBatch(members, robot, q_hat0s, h)
        return super().start_batch(members, robot, q_hat0s, h)


def _coordinate_rule(owner, L_d, G, h: float, wrap, shape: tuple[int, ...]) -> None:
    """Eq. (15) and its discrete rule in coordinates, where q ⊕ δ = q + δ and q1 ⊖ q0 = q1 − q0
    (continuous joints wrapped by ``wrap``, None where there are none), for one run
    (``(nv,)``) or N runs (``(N, nv)``), the one text of both forms::

        q̂̇ₖ  = q̇_d,k + L_d (yₖ ⊖ q̂ₖ)                                       (15)
        q̂ₖ₊₁ = q̂ₖ + h q̂̇ₖ                              (euler, G None)
        q̂ₖ₊₁ = q̂ₖ + [(q_d,k+1 ⊖ q_d,k) + G (yₖ ⊖ q̂ₖ)]   (exact, G = I − e^{−L_d h})

    Sets ``owner.velocity`` and ``owner.advance``, closures over the gains (x ↦ L_d x and
    x ↦ G x, per run or batched), the period and ``owner.state`` (the estimate q̂ or θ̂)."""
    c_h = np.full(shape, h)

    def velocity(t, y, ref, plant_velocity=None):
        e = y - owner.state
        return ref.v + L_d(e if wrap is None else wrap(e))

    if G is None:

        def advance(t, y, ref, tau, ref_next, v_hat):
            owner.state = owner.state + c_h * v_hat

    else:

        def advance(t, y, ref, tau, ref_next, v_hat):
            d_ref, e = ref_next.q - ref.q, y - owner.state
            if wrap is not None:
                d_ref, e = wrap(d_ref), wrap(e)
            owner.state = owner.state + (d_ref + G(e))

    owner.velocity, owner.advance = velocity, advance


class _CoordinateForm:
    """What the two coordinate forms share: ``velocity`` and ``advance`` are the closures of
    :func:`_coordinate_rule`, set on each instance when it is built (the methods here only
    name them for the interfaces and are never called)."""

    def velocity(self, t, y, ref, plant_velocity=None):  # pragma: no cover - replaced per instance
        raise NotImplementedError("set by _coordinate_rule")

    def advance(self, t, y, ref, tau, ref_next, v_hat):  # pragma: no cover - replaced per instance
        raise NotImplementedError("set by _coordinate_rule")


class _FlatLinearRun(_CoordinateForm, ObserverRun):
    """Eq. (15) over one run for arms with nq == nv, where q ⊕ δ = q + δ and q1 ⊖ q0 = q1 − q0
    (:func:`_coordinate_rule`; the observer's per-sample form, :meth:`LinearVelocityObserver.start`).
    The state q̂ is ``self.state``."""

    needs_plant_velocity = False

    def __init__(self, observer: LinearVelocityObserver, q_hat0: np.ndarray, h: float) -> None:
        self.observer, self.h = observer, h
        self.state = observer.initial_state(q_hat0).copy()
        nv = observer.robot.nv
        G = None
        if observer.discretization == "exact":
            G = (np.eye(nv) - expm(-observer.L_d.matrix * h)).dot
        _coordinate_rule(self, gain_product(observer.L_d), G, h, None, (nv,))

    def position(self):
        return self.state


class _LinearBatch(_CoordinateForm, ObserverBatch):
    """Eq. (15) for N runs on joint coordinates ``(N, nv)``, per-run gains L_d,i
    (:func:`_coordinate_rule`, the text of the per-run form); the state θ̂ is ``self.state``."""

    needs_plant_velocity = False

    def __init__(self, members, robot: Robot, q_hat0s, h: float) -> None:
        from armtrack.parts.chart import JointChart
        from armtrack.parts.gain_ops import GainBatch

        self.chart = chart = JointChart(robot)
        self.h = h
        self.state = chart.coordinates(np.array(q_hat0s, dtype=float))  # validated by the caller
        self.L_d = GainBatch([m.L_d for m in members])
        self.exact = members[0].discretization == "exact"
        G = None
        if self.exact:
            cache: dict[int, np.ndarray] = {}
            for m in members:
                cache.setdefault(id(m.L_d), np.eye(robot.nv) - expm(-m.L_d.matrix * h))
            self.G = np.array([cache[id(m.L_d)] for m in members])

            def G(e: np.ndarray) -> np.ndarray:
                return np.einsum("nij,nj->ni", self.G, e)

        _coordinate_rule(self, self.L_d, G, h, chart.wrap if chart.cont_v.size else None, (robot.nv,))

    def position_error(self, theta):
        return self.chart.wrap(theta - self.state)

    def finite(self):
        return np.isfinite(self.state).all(axis=1)

    def keep(self, mask):
        self.state = self.state[mask]
        self.L_d.keep(mask)
        if self.exact:
            self.G = self.G[mask]
