"""Torque laws for trajectory tracking.

* :class:`BacksteppingController` — the paper's eq. (14);
* :class:`ComputedTorqueController`, :class:`PDGravityController` — baselines to compare with;
* :class:`SlotineLiController` — Slotine and Li's passivity-based law;
* :class:`FrictionCompensated` — any of them plus a friction model fed forward on q̇_d;
* :class:`TorqueLimited` — any of them behind effort limits (deprecated: use the actuator stage
  :class:`armtrack.parts.actuators.actuator.Actuator`).
"""

from armtrack.parts.controllers.backstepping import BacksteppingController
from armtrack.parts.controllers.base import Controller
from armtrack.parts.controllers.computed_torque import ComputedTorqueController, PDGravityController
from armtrack.parts.controllers.feedforward import FrictionCompensated
from armtrack.parts.controllers.saturation import TorqueLimited
from armtrack.parts.controllers.slotine_li import SlotineLiController

__all__ = [
    "BacksteppingController",
    "ComputedTorqueController",
    "Controller",
    "FrictionCompensated",
    "PDGravityController",
    "SlotineLiController",
    "TorqueLimited",
]
