"""The observer interface.

An observer estimates the joint velocity q̇ from position measurements. Its state is a
plain float vector (layout chosen by the observer) that the simulator stores; the observer
itself is stateless, so one observer object can serve many runs.

The simulator uses it in two ways:

* continuous mode: the state moves along ``derivative`` (a tangent vector of size
  ``tangent_size``), composed with the state through ``retract``;
* sampled mode: ``step`` applies the observer's discrete-time rule over one sample period.

Per-sample and batch forms (what the sample period, :class:`armtrack.simulation.period.Period`,
calls, and anything that runs the observer one sample at a time, e.g. an online tracker):

* :meth:`Observer.start` gives an :class:`ObserverRun`: the observer with its state for one
  run, advanced sample by sample (``velocity`` then ``advance``). The default wraps
  ``velocity``/``step``; an observer may return a leaner or compiled form (same numbers).
* :meth:`Observer.start_batch` gives an :class:`ObserverBatch` for N runs on ``(N, nv)``
  arrays. The default, :class:`LoopedObserverBatch`, runs each member one at a time, so
  every observer runs in a batch; an observer may return a vectorised form.

An observer that reads the plant's true velocity (a "true velocity" source, for comparison)
sets :attr:`Observer.needs_plant_velocity`; the loop then passes ``plant_velocity=q̇`` to
``velocity`` (and to the run/batch forms). No other observer ever sees q̇.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from armtrack.parts.compiled import ObserverForm
from armtrack.reference import Reference
from armtrack.robot import Robot


class Observer(ABC):
    """Velocity observer. ``q`` is the measured configuration ``(nq,)``; estimates are ``(nv,)``."""

    #: size of the tangent vectors returned by :meth:`derivative`
    tangent_size: int
    #: True if :meth:`velocity` needs the plant's true q̇: the loop then calls
    #: ``velocity(t, q, ref, state, plant_velocity=v)`` (a true-velocity source; a real
    #: position-only observer leaves it False and never receives q̇)
    needs_plant_velocity: bool = False
    #: True for a discrete-time rule with no continuous-time form (it refuses ``mode="continuous"``)
    sampled_only: bool = False

    @abstractmethod
    def initial_state(self, q_hat0: np.ndarray, v_hat0: np.ndarray | None = None) -> np.ndarray:
        """The observer state for an initial position estimate ``q̂(0)`` ``(nq,)``."""

    @abstractmethod
    def velocity(self, t: float, q: np.ndarray, ref: Reference, state: np.ndarray) -> np.ndarray:
        """The velocity estimate q̂̇ ``(nv,)`` (rad/s) given the measurement and the state."""

    @abstractmethod
    def position(self, state: np.ndarray) -> np.ndarray:
        """The position estimate q̂ ``(nq,)`` held in ``state``."""

    @abstractmethod
    def derivative(
        self,
        t: float,
        q: np.ndarray,
        ref: Reference,
        state: np.ndarray,
        tau: np.ndarray,
        *,
        v_hat: np.ndarray | None = None,
    ) -> np.ndarray:
        """Time derivative of the state as a tangent vector ``(tangent_size,)``.

        ``v_hat``, if given, is :meth:`velocity` of the same arguments, already computed by the
        caller; observers whose derivative contains it reuse it instead of recomputing it."""

    @abstractmethod
    def retract(self, state: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """The state moved by the tangent vector ``delta`` (``state ⊕ delta``)."""

    @abstractmethod
    def step(
        self,
        t: float,
        q: np.ndarray,
        ref: Reference,
        state: np.ndarray,
        tau: np.ndarray,
        dt: float,
        ref_next: Reference,
        *,
        v_hat: np.ndarray | None = None,
    ) -> np.ndarray:
        """The state at ``t + dt`` under the observer's discrete-time rule (sampled mode).

        ``q`` and ``tau`` are the sample taken and the torque applied at ``t``; ``ref_next``
        is the reference at ``t + dt``; ``v_hat`` as in :meth:`derivative`."""

    def describe(self) -> dict:
        """A JSON-ready description (name and gains) for results and summaries."""
        return {"observer": type(self).__name__}

    # ------------------------------------------------------------------ per-sample and batch forms
    def start(self, q_hat0: np.ndarray, h: float, *, v_hat0: np.ndarray | None = None) -> ObserverRun:
        """This observer over one sampled run of period h (s), starting from q̂(0) = ``q_hat0``
        ``(nq,)``. Default: :class:`ObserverRun` through :meth:`velocity` and :meth:`step`."""
        return ObserverRun(self, self.initial_state(q_hat0, v_hat0), h)

    def native_form(self, h: float | None) -> ObserverForm | None:
        """This observer's compiled form (one of the dataclasses of :mod:`armtrack.parts.compiled`,
        run by :mod:`armtrack.simulation.native`) for a sampled loop of period h (s), or for
        continuous time when h is None; None when it has none there (the default)."""
        return None

    def start_batch(
        self, members: Sequence[Observer], robot: Robot, q_hat0s: Sequence[np.ndarray], h: float
    ) -> ObserverBatch:
        """The observers ``members`` (this one among them, typically the first) over N runs of
        ``robot``, from the configurations ``q_hat0s`` (one ``(nq,)`` per run). Default:
        :class:`LoopedObserverBatch` (one run at a time); an observer class may return a
        vectorised form when every member is of its kind."""
        return LoopedObserverBatch(members, robot, q_hat0s, h)


class ObserverRun:
    """An observer and its state over one sampled run (see :meth:`Observer.start`).

    Per sample k: ``v_hat = velocity(t, y, ref)`` with the measurement y ``(nq,)``, then (after
    the controller) ``advance(t, y, ref, tau, ref_next, v_hat)``. ``state`` is the current
    observer state; :meth:`position` the position estimate q̂ ``(nq,)``.
    """

    def __init__(self, observer: Observer, state: np.ndarray, h: float) -> None:
        self.observer, self.state, self.h = observer, state, h
        self.needs_plant_velocity = observer.needs_plant_velocity

    def velocity(self, t: float, y: np.ndarray, ref: Reference, plant_velocity: np.ndarray | None = None) -> np.ndarray:
        """q̂̇ ``(nv,)`` at sample time t from the measurement y and the reference."""
        if self.needs_plant_velocity:
            return self.observer.velocity(t, y, ref, self.state, plant_velocity=plant_velocity)  # type: ignore[call-arg]
        return self.observer.velocity(t, y, ref, self.state)

    def advance(
        self, t: float, y: np.ndarray, ref: Reference, tau: np.ndarray, ref_next: Reference, v_hat: np.ndarray
    ) -> None:
        """Apply the observer's discrete rule over [t, t + h) (τ is the torque applied at t)."""
        self.state = self.observer.step(t, y, ref, self.state, tau, self.h, ref_next, v_hat=v_hat)

    def position(self) -> np.ndarray:
        return self.observer.position(self.state)


class ObserverBatch(ABC):
    """N runs of observers on joint coordinates: measurements Y and estimates ``(N, nv)``;
    ``ref`` is a :class:`Reference` whose ``q`` holds joint coordinates θ_d, ``(nv,)`` when all
    runs share the reference or ``(N, nv)``."""

    needs_plant_velocity: bool = False

    @abstractmethod
    def velocity(self, t: float, Y: np.ndarray, ref: Reference, plant_velocity: np.ndarray | None = None) -> np.ndarray:
        """q̂̇ ``(N, nv)``; ``t`` is the common time (s) or ``(N,)`` one time per run."""

    @abstractmethod
    def advance(
        self, t: float, Y: np.ndarray, ref: Reference, tau: np.ndarray, ref_next: Reference, v_hat: np.ndarray
    ) -> None:
        """Apply the discrete rule over one period."""

    @abstractmethod
    def position_error(self, theta: np.ndarray) -> np.ndarray:
        """θ ⊖ θ̂ ``(N, nv)`` (continuous joints wrapped), so that θ̂ = θ − this, unwrapped."""

    @abstractmethod
    def finite(self) -> np.ndarray:
        """``(N,)``: whether each run's observer state is finite."""

    @abstractmethod
    def keep(self, mask: np.ndarray) -> None:
        """Drop the runs where ``mask`` ``(N,)`` is False."""


class LoopedObserverBatch(ObserverBatch):
    """Any observers in a batch, one :class:`ObserverRun` per run."""

    def __init__(self, members: Sequence[Observer], robot: Robot, q_hat0s: Sequence[np.ndarray], h: float) -> None:
        self.robot = robot
        self.runs = [m.start(q0, h) for m, q0 in zip(members, q_hat0s, strict=True)]
        self.needs_plant_velocity = any(r.needs_plant_velocity for r in self.runs)

    def _ref(self, ref: Reference, i: int) -> Reference:
        th = ref.q if ref.q.ndim == 1 else ref.q[i]
        v = ref.v if ref.v.ndim == 1 else ref.v[i]
        a = ref.a if ref.a.ndim == 1 else ref.a[i]
        return Reference(self.robot.to_configuration(th), v, a)

    def velocity(self, t, Y, ref, plant_velocity=None):
        conf = self.robot.to_configuration
        return np.array(
            [
                run.velocity(
                    t if np.ndim(t) == 0 else float(t[i]),
                    conf(Y[i]),
                    self._ref(ref, i),
                    None if plant_velocity is None else plant_velocity[i],
                )
                for i, run in enumerate(self.runs)
            ]
        )

    def advance(self, t, Y, ref, tau, ref_next, v_hat):
        conf = self.robot.to_configuration
        for i, run in enumerate(self.runs):
            run.advance(t, conf(Y[i]), self._ref(ref, i), tau[i], self._ref(ref_next, i), v_hat[i])

    def position_error(self, theta):
        model, conf = self.robot.model, self.robot.to_configuration
        return np.array([pin.difference(model, run.position(), conf(theta[i])) for i, run in enumerate(self.runs)])

    def finite(self):
        return np.array([bool(np.all(np.isfinite(run.state))) for run in self.runs])

    def keep(self, mask):
        self.runs = [r for r, k in zip(self.runs, mask, strict=True) if k]
