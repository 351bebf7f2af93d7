"""Velocity observers: estimates of q̇ from position measurements."""

from armtrack.observers.base import Observer
from armtrack.observers.linear import LinearVelocityObserver

__all__ = ["LinearVelocityObserver", "Observer"]
