"""Velocity observers: estimates of q̇ from position measurements.

* :class:`LinearVelocityObserver` — the paper's eq. (15);
* :class:`DirtyDerivativeObserver` — filtered finite difference, no model, no reference;
* :class:`ModelBasedObserver` — copy of the dynamics with position-error injection;
* :class:`BackwardDifferenceObserver` — (qₖ − qₖ₋₁)/h, no filter;
* :class:`KalmanVelocityObserver` — steady-state Kalman filter per joint;
* :class:`HighGainObserver` — Khalil's high-gain observer;
* :class:`TrueVelocity` — the plant's own q̇ (a yardstick, not realisable).
"""

from armtrack.observers.backward_difference import BackwardDifferenceObserver
from armtrack.observers.base import Observer
from armtrack.observers.dirty_derivative import DirtyDerivativeObserver
from armtrack.observers.high_gain import HighGainObserver
from armtrack.observers.kalman import KalmanVelocityObserver
from armtrack.observers.linear import LinearVelocityObserver
from armtrack.observers.model_based import ModelBasedObserver
from armtrack.observers.true_velocity import TrueVelocity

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
