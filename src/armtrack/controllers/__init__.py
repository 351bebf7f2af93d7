"""Torque laws for trajectory tracking."""

from armtrack.controllers.backstepping import BacksteppingController
from armtrack.controllers.base import Controller

__all__ = ["BacksteppingController", "Controller"]
