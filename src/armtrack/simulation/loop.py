"""The sampled closed loop, defined once: one sample period and the loop over periods.

One period of length h (tₖ = k h), the same for a single run, a batch and the sampled-loop
linearisation:

    yₖ   = sensor(tₖ, qₖ)                          measurement (exact q without a sensor)
    q̂̇ₖ  = observer.velocity(tₖ, yₖ, refₖ)         velocity estimate (eq. 15 by default)
    uₖ   = controller.torque(tₖ, yₖ, q̂̇ₖ, refₖ)     torque command (eq. 14 by default)
    τₖ   = actuator(tₖ, uₖ)                        what the drives deliver (uₖ without one)
    observer.advance(tₖ, yₖ, refₖ, τₖ, refₖ₊₁, q̂̇ₖ)  the observer's discrete rule
    controller.advance(tₖ, yₖ, refₖ, τₖ, refₖ₊₁, q̂̇ₖ)  a stateful controller's rule (only those)
    (q, q̇)ₖ₊₁ = plant.step(tₖ, qₖ, q̇ₖ, τₖ)          τₖ held over [tₖ, tₖ₊₁) (zero-order hold)

:class:`Parts` holds the five per-run (or batch) forms; :func:`one_period` is the period,
:func:`run` the loop that records every ``every``-th sample and checks for divergence after
each period. Single runs (:func:`armtrack.simulate`) use the per-run forms on configurations
``(nq,)``; batches (:func:`armtrack.simulation.simulate_batch`) the batch forms on joint
coordinates ``(N, nv)``, with a monitor that drops diverged runs (``keep``). The text of the
period is the same for both: :func:`run` inlines :func:`one_period` (a test checks they agree).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from armtrack.parts.controllers.stateful import is_stateful
from armtrack.reference import Reference

Monitor = Callable[[float, np.ndarray, np.ndarray, np.ndarray, Any], "np.ndarray | None"]
Recorder = Callable[[int, float, np.ndarray, np.ndarray, Any, np.ndarray, np.ndarray], None]


@dataclass
class Parts:
    """The five stages of one loop (per-run forms, or batch forms for a batch).

    Attributes:
        observer: an :class:`~armtrack.parts.observers.base.ObserverRun` (or ``ObserverBatch``).
        controller: anything with ``torque(t, y, v_hat, ref)`` (``ControllerRun``/``ControllerBatch``).
        plant: a :class:`~armtrack.parts.plants.PlantRun` (or ``PlantBatch``).
        sensor: a :class:`~armtrack.parts.sensors.encoder.SensorRun` or None (exact measurement).
        actuator: an :class:`~armtrack.parts.actuators.actuator.ActuatorRun` or None (τ = u).
    """

    observer: Any
    controller: Any
    plant: Any
    sensor: Any = None
    actuator: Any = None

    def keep(self, mask: np.ndarray) -> None:
        """Batch forms: drop the runs where ``mask`` is False."""
        for part in (self.observer, self.controller, self.plant, self.sensor, self.actuator):
            if part is not None:
                part.keep(mask)

    def reports(self) -> dict[str, dict]:
        """What the sensor and actuator stages did (their ``report()``), for ``result.info``."""
        out = {}
        report = getattr(self.controller, "report", None) if is_stateful(self.controller) else None
        if report is not None and (rep := report()) is not None:
            out["controller"] = rep
        if self.sensor is not None:
            out["sensor"] = self.sensor.report()
        if self.actuator is not None:
            out["actuator"] = self.actuator.report()
        return out


def sample(
    parts: Parts, t: float, q: np.ndarray, v: np.ndarray, ref: Reference
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The measurement half of a period at tₖ: ``(y, q̂̇, τ)``."""
    y = q if parts.sensor is None else parts.sensor.measure(t, q)
    obs = parts.observer
    v_hat = obs.velocity(t, y, ref, v) if obs.needs_plant_velocity else obs.velocity(t, y, ref)
    tau = parts.controller.torque(t, y, v_hat, ref)
    if parts.actuator is not None:
        tau = parts.actuator.apply(t, tau)
    return y, v_hat, tau


def one_period(
    parts: Parts, t: float, q: np.ndarray, v: np.ndarray, ref: Reference, ref_next: Reference
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One sample period from tₖ: ``(qₖ₊₁, q̇ₖ₊₁, dx, q̂̇ₖ, τₖ)``; the observer's state advances in place."""
    y, v_hat, tau = sample(parts, t, q, v, ref)
    parts.observer.advance(t, y, ref, tau, ref_next, v_hat)
    if is_stateful(parts.controller):
        parts.controller.advance(t, y, ref, tau, ref_next, v_hat)
    q1, v1, dx = parts.plant.step(t, q, v, tau)
    return q1, v1, dx, v_hat, tau


def run(
    parts: Parts,
    refs: Iterable[Reference],
    q: np.ndarray,
    v: np.ndarray,
    h: float,
    n_steps: int,
    every: int,
    record: Recorder,
    monitor: Monitor,
    *,
    tick: Callable[[], None] | None = None,
    report: Callable[[float], None] | None = None,
) -> None:
    """Run periods 0 … n_steps − 1 from (q, q̇), recording samples 0, every, 2 every, … n_steps.

    Args:
        parts: the stages.
        refs: the references at t₀, t₁, … t_{n_steps}, iterated once (a lazy iterable keeps
            memory flat and creates no long-lived objects); a batch's has ``keep(mask)``.
        q, v: initial state (configuration and velocity, or θ and q̇ ``(N, nv)`` for a batch).
        record: ``record(row, t, q, v, observer, v_hat, tau)`` at the recorded samples.
        monitor: ``monitor(t, q, v, dx, observer)`` after each period (dx: the plant's tangent
            displacement over it, which a monitor sums into unwrapped coordinates when it needs
            them): raises, returns None (all runs fine) or a mask of the runs to keep (a batch
            drops the others).
        tick: called after each period (a batch chooses its thread count there).
        report: progress callback taking the fraction done.
    """
    obs, ctrl, plant = parts.observer, parts.controller, parts.plant
    velocity, advance, torque, step = obs.velocity, obs.advance, ctrl.torque, plant.step
    sense = None if parts.sensor is None else parts.sensor.measure
    act = None if parts.actuator is None else parts.actuator.apply
    needs_v = obs.needs_plant_velocity
    ctrl_advance = ctrl.advance if is_stateful(ctrl) else None
    row, next_row = 0, 0
    upcoming = iter(refs)
    ref_next = next(upcoming)
    for k in range(n_steps + 1):
        # ---- the period of one_period(), inlined (the hot loop of every sampled run)
        t = k * h
        ref = ref_next
        y = q if sense is None else sense(t, q)
        v_hat = velocity(t, y, ref, v) if needs_v else velocity(t, y, ref)
        tau = torque(t, y, v_hat, ref)
        if act is not None:
            tau = act(t, tau)
        if k == next_row:
            record(row, t, q, v, obs, v_hat, tau)
            row += 1
            next_row += every
        if k == n_steps:
            break
        ref_next = next(upcoming)
        advance(t, y, ref, tau, ref_next, v_hat)
        if ctrl_advance is not None:
            ctrl_advance(t, y, ref, tau, ref_next, v_hat)
        q, v, dx = step(t, q, v, tau)
        # ---- end of the period
        keep = monitor(t + h, q, v, dx, obs)
        if keep is not None:
            if not keep.any():
                break
            parts.keep(keep)
            q, v = q[keep], v[keep]
            refs.keep(keep)  # type: ignore[attr-defined]  (only batches drop runs)
            ref_next = Reference(*(r if r.ndim == 1 else r[keep] for r in ref_next))
        if tick is not None:
            tick()
        if report and k % 100 == 0:
            report(k / n_steps)
