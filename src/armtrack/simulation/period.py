"""The sample period, written once: sensor → observer → controller → actuator → plant.

One period of length h from tₖ = k h, on the five parts' per-run forms (configurations
``(nq,)``, :class:`~armtrack.reference.Reference` of configurations) or their batch forms
(joint coordinates θ ``(N, nv)``, references of θ_d):

    yₖ   = sensor(tₖ, qₖ)                           measurement (exact q without a sensor)
    q̂̇ₖ  = observer.velocity(tₖ, yₖ, refₖ)          velocity estimate (eq. 15 by default)
    uₖ   = controller.torque(tₖ, yₖ, q̂̇ₖ, refₖ)      torque command (eq. 14 by default)
    τₖ   = actuator(tₖ, uₖ)                         what the drives deliver (uₖ without one)
    observer.advance(tₖ, yₖ, refₖ, τₖ, refₖ₊₁, q̂̇ₖ)   the observer's discrete rule
    controller.advance(tₖ, yₖ, refₖ, τₖ, refₖ₊₁, q̂̇ₖ) a stateful controller's rule (only those)
    (q, q̇)ₖ₊₁ = plant.step(tₖ, qₖ, q̇ₖ, τₖ)           τₖ held over [tₖ, tₖ₊₁) (zero-order hold)

:class:`Period` is that text, the only one in Python: the sampled loop of
:func:`armtrack.simulate` and of :func:`armtrack.simulation.simulate_batch`
(:func:`armtrack.simulation.loop.run`), the sampled-loop check (which linearises one call of
it, :mod:`armtrack.simulation.stability`) and the online
:class:`~armtrack.online.Tracker` (its measurement half, one sample at a time) all call it.
The compiled sample period (:mod:`armtrack.simulation.native`) is the same text in C++.

:class:`ContinuousRhs` is the same parts as an ODE, the continuous mode's right-hand side,
built from their continuous methods (``observer.velocity``/``derivative``,
``controller.torque``, ``plant.forward_dynamics``, the actuator's saturation); a controller
with a state of its own (:mod:`armtrack.parts.controllers.stateful`) adds its state after the
observer's, integrated by its ``state_derivative``, and its torque is ``torque_with`` that state.

Units: t, h (s); q (rad, m for prismatic joints), q̇, q̂̇ (rad/s); τ (N·m).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from armtrack.parts.controllers.stateful import is_stateful
from armtrack.reference import Reference

#: ``measure(t, q, v, ref) -> (y, q̂̇, τ)``: the measurement half of a period
Measure = Callable[[float, Any, Any, Reference], tuple[Any, Any, Any]]
#: ``advance(t, q, v, y, ref, τ, ref_next, q̂̇) -> (q⁺, q̇⁺, dx)``: the rest of it
Advance = Callable[..., tuple[Any, Any, Any]]


class Period:
    """One sample period over the parts of one run (per-run forms) or of N runs (batch forms).

    Args:
        observer: an :class:`~armtrack.parts.observers.base.ObserverRun` (``Observer.start``) or
            an ``ObserverBatch`` (``Observer.start_batch``).
        controller: a ``ControllerRun`` (``Controller.start``) or a ``ControllerBatch``; one
            with a state of its own (``stateful``, e.g. a ``StatefulRun``) advances it after
            the observer, with the delivered τₖ.
        plant: a :class:`~armtrack.parts.plants.PlantRun` (``Plant.start``) or a ``PlantBatch``;
            None when the arm is outside (the online tracker's driver steps it).
        sensor: a ``SensorRun`` (``Encoder.start``/``start_batch``), or None: y = q.
        actuator: an ``ActuatorRun`` (``Actuator.start``/``start_batch``), or None: τ = u.

    The two halves, :attr:`measure` and :attr:`advance`, are closures over the parts' bound
    methods (made once here, nothing looked up per sample); a loop that records between them
    calls the halves, the sampled-loop check calls the whole period (:meth:`__call__`).
    """

    def __init__(self, observer: Any, controller: Any, plant: Any = None, sensor: Any = None, actuator: Any = None):
        self.observer, self.controller, self.plant = observer, controller, plant
        self.sensor, self.actuator = sensor, actuator
        self.measure: Measure = _measure(observer, controller, sensor, actuator)
        self.advance: Advance = _advance(observer, plant, controller)

    def __call__(
        self, t: float, q: np.ndarray, v: np.ndarray, ref: Reference, ref_next: Reference
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The whole period from tₖ: ``(qₖ₊₁, q̇ₖ₊₁, dx, q̂̇ₖ, τₖ)``; the observer (and any
        sensor or actuator) state advances in place. dx = qₖ₊₁ ⊖ qₖ ``(nv,)``."""
        y, v_hat, tau = self.measure(t, q, v, ref)
        q1, v1, dx = self.advance(t, q, v, y, ref, tau, ref_next, v_hat)
        return q1, v1, dx, v_hat, tau

    def held(self, t: float, y: np.ndarray, ref: Reference, tau: np.ndarray, ref_next: Reference) -> None:
        """A period whose sample was missed (online tracking): the observer re-estimates from
        the last measurement ``y`` and advances with the last torque ``tau``, both held."""
        v_hat = self.observer.velocity(t, y, ref)
        self.observer.advance(t, y, ref, tau, ref_next, v_hat)
        if is_stateful(self.controller):
            self.controller.advance(t, y, ref, tau, ref_next, v_hat)

    def keep(self, mask: np.ndarray) -> None:
        """Batch forms: drop the runs where ``mask`` ``(N,)`` is False."""
        for part in (self.observer, self.controller, self.plant, self.sensor, self.actuator):
            if part is not None:
                part.keep(mask)

    def reports(self) -> dict[str, dict]:
        """What the sensor and actuator stages did (their ``report()``), and a stateful
        controller's report when it has one (e.g. a detected collision), for ``result.info``."""
        out = {}
        report = getattr(self.controller, "report", None) if is_stateful(self.controller) else None
        if report is not None and (rep := report()) is not None:
            out["controller"] = rep
        if self.sensor is not None:
            out["sensor"] = self.sensor.report()
        if self.actuator is not None:
            out["actuator"] = self.actuator.report()
        return out


def _measure(observer: Any, controller: Any, sensor: Any, actuator: Any) -> Measure:
    """The measurement half: yₖ, q̂̇ₖ (the plant's q̇ only to an observer that asks), τₖ. Without a
    sensor, an actuator or an observer that reads q̇ (the default loop) the same text with those
    stages left out: no test per sample for stages that are not there."""
    velocity, torque = observer.velocity, controller.torque
    sense = None if sensor is None else sensor.measure
    act = None if actuator is None else actuator.apply
    needs_v = observer.needs_plant_velocity

    def measure(t, q, v, ref):
        y = q if sense is None else sense(t, q)
        v_hat = velocity(t, y, ref, v) if needs_v else velocity(t, y, ref)
        tau = torque(t, y, v_hat, ref)
        return y, v_hat, (tau if act is None else act(t, tau))

    def measure_exact(t, q, v, ref):  # y = q, τ = u
        v_hat = velocity(t, q, ref)
        return q, v_hat, torque(t, q, v_hat, ref)

    return measure_exact if sense is None and act is None and not needs_v else measure


def _advance(observer: Any, plant: Any, controller: Any = None) -> Advance:
    """The rest of the period: the observer's discrete rule (and a stateful controller's), then
    the plant's step with τ held (without a plant, the state is returned as it is and dx is None)."""
    rule = observer.advance
    if is_stateful(controller):
        rule = _both(observer.advance, controller.advance)
    if plant is None:

        def observer_only(t, q, v, y, ref, tau, ref_next, v_hat):
            rule(t, y, ref, tau, ref_next, v_hat)
            return q, v, None

        return observer_only
    step = plant.step

    def advance(t, q, v, y, ref, tau, ref_next, v_hat):
        rule(t, y, ref, tau, ref_next, v_hat)
        return step(t, q, v, tau)

    return advance


def _both(observer_rule: Callable, controller_rule: Callable) -> Callable:
    """The observer's discrete rule, then the controller's, with the same arguments."""

    def rule(t, y, ref, tau, ref_next, v_hat):
        observer_rule(t, y, ref, tau, ref_next, v_hat)
        controller_rule(t, y, ref, tau, ref_next, v_hat)

    return rule


class ContinuousRhs:
    """The same parts as one ODE (continuous mode): from (t, q, q̇, s) and the reference,

        q̂̇ = observer.velocity(t, q, ref, s)               (eq. 15 by default)
        τ  = sat(controller.torque(t, q, q̂̇, ref))          (eq. 14; clipped to ±τ_max)
        q̈  = plant.forward_dynamics(t, q, q̇, τ)             (eq. 1 with the plant's effects)
        ṡ  = observer.derivative(t, q, ref, s, τ, v_hat=q̂̇)

    and :meth:`__call__` returns the state derivative ``[q̇, q̈, ṡ]`` ``(2 nv + m,)`` in the
    tangent layout of :func:`armtrack.simulate` (m = ``observer.tangent_size``). A stateful
    controller (:class:`~armtrack.parts.controllers.stateful.StatefulController`, given itself,
    not its run) has its state c ``(state_size,)`` too:

        τ  = sat(controller.torque_with(t, q, q̂̇, ref, c)),   ċ = controller.state_derivative(t, q, q̂̇, ref, c, τ)

    and the derivative is ``[q̇, q̈, ṡ, ċ]`` (:meth:`__call__` takes c).

    Args:
        observer: an :class:`~armtrack.parts.observers.Observer` (its plain methods; its state
            is the ODE's).
        controller: anything with ``torque(t, q, q̂̇, ref)`` (a ``ControllerRun``), or a
            ``StatefulController``.
        plant: a :class:`~armtrack.parts.plants.Plant`.
        tau_max: the actuator's saturation ``(nv,)`` (N·m), or None.
    """

    def __init__(self, observer: Any, controller: Any, plant: Any, tau_max: np.ndarray | None = None) -> None:
        self.observer, self.controller, self.plant, self.tau_max = observer, controller, plant, tau_max
        #: the controller has a state of its own (``rhs`` then takes it and returns its derivative)
        self.stateful = is_stateful(controller)
        self.rhs = (_stateful_rhs if self.stateful else _plain_rhs)(observer, controller, plant, tau_max)

    def __call__(
        self, t: float, q: np.ndarray, v: np.ndarray, state: np.ndarray, ref: Reference, c: np.ndarray | None = None
    ) -> np.ndarray:
        """``[q̇, q̈, ṡ]`` ``(2 nv + m,)`` at time t (s) for configuration q ``(nq,)``, velocity q̇
        ``(nv,)`` and observer state s; ``[q̇, q̈, ṡ, ċ]`` with a stateful controller's state c."""
        return self.rhs(t, q, v, state, ref, c) if self.stateful else self.rhs(t, q, v, state, ref)


def _plain_rhs(observer: Any, controller: Any, plant: Any, tau_max: np.ndarray | None):
    velocity, derivative, torque = observer.velocity, observer.derivative, controller.torque
    dynamics, needs_v, concat, clip = plant.forward_dynamics, observer.needs_plant_velocity, np.concatenate, np.clip

    def rhs(t: float, q: np.ndarray, v: np.ndarray, state: np.ndarray, ref: Reference) -> np.ndarray:
        v_hat = velocity(t, q, ref, state, plant_velocity=v) if needs_v else velocity(t, q, ref, state)
        tau = torque(t, q, v_hat, ref)
        if tau_max is not None:
            tau = clip(tau, -tau_max, tau_max)
        return concat([v, dynamics(t, q, v, tau), derivative(t, q, ref, state, tau, v_hat=v_hat)])

    return rhs


def _stateful_rhs(observer: Any, controller: Any, plant: Any, tau_max: np.ndarray | None):
    velocity, derivative = observer.velocity, observer.derivative
    torque, state_derivative = controller.torque_with, controller.state_derivative
    dynamics, needs_v, concat, clip = plant.forward_dynamics, observer.needs_plant_velocity, np.concatenate, np.clip

    def rhs(t: float, q: np.ndarray, v: np.ndarray, state: np.ndarray, ref: Reference, c: np.ndarray) -> np.ndarray:
        v_hat = velocity(t, q, ref, state, plant_velocity=v) if needs_v else velocity(t, q, ref, state)
        tau = torque(t, q, v_hat, ref, c)
        if tau_max is not None:
            tau = clip(tau, -tau_max, tau_max)
        ds = derivative(t, q, ref, state, tau, v_hat=v_hat)
        return concat([v, dynamics(t, q, v, tau), ds, state_derivative(t, q, v_hat, ref, c, tau)])

    return rhs
