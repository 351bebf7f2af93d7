"""Controllers with a state of their own: an integral of z1, adapted parameters, a disturbance
estimate. The state is carried the way an observer carries its own (parts/observers/base.py):

* the controller object is stateless (one object serves many runs) and states its rule once:
  :meth:`StatefulController.torque_with` (the law, given the state s), :meth:`~StatefulController.state_derivative`
  (ṡ, continuous mode) and :meth:`~StatefulController.state_step` (s at tₖ₊₁, sampled mode);
* :meth:`StatefulController.start` gives a :class:`StatefulRun`, the controller and its state over
  one sampled run: ``torque(t, y, q̂̇, ref)`` at each sample, then ``advance(t, y, ref, τ,
  ref_next, q̂̇)`` with the torque τ the actuator delivered (the loop calls it after the
  observer's ``advance``; :attr:`StatefulRun.stateful` tells it to);
* the batch form (:class:`~armtrack.parts.controllers.base.LoopedControllerBatch`) keeps one run
  per member and advances each;
* in continuous mode the simulator appends s to the ODE state after the observer's and
  integrates ``state_derivative`` (τ as delivered: clipped to the actuator's saturation).

The state starts at :meth:`~StatefulController.initial_state` of the first sample's (q, q̂̇)
(a run does not know q̂̇ before its first sample). :meth:`StatefulController.torque` (the
plain law, for code that holds no state, e.g. the sampled-loop check's linearisation) is the
law with the state at that start value.

Units: t, h (s); q (rad), q̂̇ (rad/s); τ (N·m); the state's units are the controller's.
"""

from __future__ import annotations

from abc import abstractmethod

import numpy as np

from armtrack.parts.controllers.base import Controller
from armtrack.reference import Reference


class StatefulController(Controller):
    """A torque law τ(t, q, q̂̇, ref, s) with a state s ``(state_size,)`` (see the module)."""

    #: the loop advances this controller's state after every sample (and integrates it in
    #: continuous mode)
    stateful = True
    #: size of the state vector s
    state_size: int

    @abstractmethod
    def initial_state(self, q: np.ndarray, v_hat: np.ndarray) -> np.ndarray:
        """s at the first sample, from its configuration q ``(nq,)`` and estimate q̂̇ ``(nv,)``."""

    @abstractmethod
    def torque_with(self, t: float, q: np.ndarray, v_hat: np.ndarray, ref: Reference, state: np.ndarray) -> np.ndarray:
        """τ ``(nv,)`` (N·m) with the state s."""

    @abstractmethod
    def state_derivative(
        self, t: float, q: np.ndarray, v_hat: np.ndarray, ref: Reference, state: np.ndarray, tau: np.ndarray
    ) -> np.ndarray:
        """ṡ ``(state_size,)`` given the torque τ ``(nv,)`` delivered at t (continuous mode)."""

    @abstractmethod
    def state_step(
        self, t: float, q: np.ndarray, v_hat: np.ndarray, ref: Reference, state: np.ndarray, tau: np.ndarray, h: float
    ) -> np.ndarray:
        """s at t + h from s at t, τ ``(nv,)`` delivered over [t, t + h) held (sampled mode)."""

    def torque(self, t: float, q: np.ndarray, v_hat: np.ndarray, ref: Reference) -> np.ndarray:
        """The law with its state at the start value :meth:`initial_state` (q, q̂̇)."""
        return self.torque_with(t, q, v_hat, ref, self.initial_state(q, v_hat))

    def start(self, h: float) -> StatefulRun:
        """This controller and its state over one sampled run of period h (s)."""
        return StatefulRun(self, h)

    def compiled_run(self, h: float, state: np.ndarray, steps: int, events: int) -> StatefulRun:
        """The run of period h (s) that the compiled sample period made: its state ``state``
        after its last period, ``steps`` periods advanced, ``events`` the controller's own count
        (e.g. the periods an integral was held); what :meth:`report` reads. Default: a fresh
        run (:meth:`start`) holding that state."""
        run = self.start(h)
        run.state, run.t = np.array(state, dtype=float), steps * h
        return run

    def report(self, run: StatefulRun) -> dict | None:
        """What a run did, for ``result.info["controller"]`` (default: :meth:`report_state` of its
        last state)."""
        return None if run.state is None else self.report_state(run.state)

    def report_state(self, state: np.ndarray) -> dict | None:
        """What the state at the end of a run says, for ``result.info["controller"]`` (also in
        continuous mode, where there is no run); default nothing."""
        return None


class StatefulRun:
    """A :class:`StatefulController` and its state s over one sampled run (see the module).

    Per sample k: ``tau = torque(t, y, q̂̇, ref)``; after the actuator, ``advance(t, y, ref, τ,
    ref_next, q̂̇)`` with the delivered τ. :attr:`state` is s (None before the first sample);
    :attr:`t` the time of the last sample.
    """

    stateful = True

    def __init__(self, controller: StatefulController, h: float) -> None:
        self.controller, self.h = controller, h
        self.state: np.ndarray | None = None
        self.t = 0.0

    def torque(self, t: float, q: np.ndarray, v_hat: np.ndarray, ref: Reference) -> np.ndarray:
        if self.state is None:
            self.state = self.controller.initial_state(q, v_hat)
        return self.controller.torque_with(t, q, v_hat, ref, self.state)

    def advance(
        self, t: float, y: np.ndarray, ref: Reference, tau: np.ndarray, ref_next: Reference, v_hat: np.ndarray
    ) -> None:
        """The state's discrete rule over [t, t + h)."""
        state = self.controller.initial_state(y, v_hat) if self.state is None else self.state
        self.state = self.controller.state_step(t, y, v_hat, ref, state, tau, self.h)
        self.t = t + self.h

    def report(self) -> dict | None:
        return self.controller.report(self)

    def alarm(self) -> str | None:
        """A sentence when the run asks to stop the arm (e.g. a detected contact), else None; a
        drive stops with zero torque on it (default: never)."""
        return None

    def series(self) -> dict[str, np.ndarray]:
        """Per-sample series ``(samples, nv)`` the run recorded, by name (default none), for the
        result's ``extra`` (one row per torque call, so the recorded rows are every ``every``-th)."""
        return {}


class HeldState:
    """A stateful controller seen with its state held at the start value (``torque`` only, no
    ``advance``): what the sampled-loop check linearises, since its one-period map does not
    carry the controller's state (docs/derivations.md, section 5)."""

    def __init__(self, controller: StatefulController) -> None:
        self.torque = controller.torque


def is_stateful(part: object) -> bool:
    """Whether the loop must advance ``part`` (a controller, its run or its batch) after each sample."""
    return bool(getattr(part, "stateful", False))


__all__ = ["HeldState", "StatefulController", "StatefulRun", "is_stateful"]
