"""Velocity observers: estimates of q̇ from position measurements.

* :class:`LinearVelocityObserver` — the paper's eq. (15);
* :class:`DirtyDerivativeObserver` — filtered finite difference, no model, no reference;
* :class:`ModelBasedObserver` — copy of the dynamics with position-error injection;
* :class:`BackwardDifferenceObserver` — (qₖ − qₖ₋₁)/h, no filter;
* :class:`KalmanVelocityObserver` — steady-state Kalman filter per joint;
* :class:`HighGainObserver` — Khalil's high-gain observer;
* :class:`TrueVelocity` — the plant's own q̇ (a yardstick, not realisable).
"""

from armtrack.parts.observers.backward_difference import BackwardDifferenceObserver
from armtrack.parts.observers.base import Observer
from armtrack.parts.observers.dirty_derivative import DirtyDerivativeObserver
from armtrack.parts.observers.high_gain import HighGainObserver
from armtrack.parts.observers.kalman import KalmanVelocityObserver
from armtrack.parts.observers.linear import LinearVelocityObserver
from armtrack.parts.observers.model_based import ModelBasedObserver
from armtrack.parts.observers.true_velocity import TrueVelocity

__all__ = [
    "BackwardDifferenceObserver",
    "DirtyDerivativeObserver",
    "HighGainObserver",
    "KalmanVelocityObserver",
    "LinearVelocityObserver",
    "ModelBasedObserver",
    "Observer",
    "TrueVelocity",
]
