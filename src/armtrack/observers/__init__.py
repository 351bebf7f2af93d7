"""Velocity observers: estimates of q̇ from position measurements.

* :class:`LinearVelocityObserver` — the paper's eq. (15);
* :class:`DirtyDerivativeObserver` — filtered finite difference, no model, no reference;
* :class:`ModelBasedObserver` — copy of the dynamics with position-error injection.
"""

from armtrack.observers.base import Observer
from armtrack.observers.dirty_derivative import DirtyDerivativeObserver
from armtrack.observers.linear import LinearVelocityObserver
from armtrack.observers.model_based import ModelBasedObserver

__all__ = ["DirtyDerivativeObserver", "LinearVelocityObserver", "ModelBasedObserver", "Observer"]
