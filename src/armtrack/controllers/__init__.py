"""Torque laws for trajectory tracking.

* :class:`BacksteppingController` — the paper's eq. (14);
* :class:`ComputedTorqueController`, :class:`PDGravityController` — baselines to compare with;
* :class:`SlotineLiController` — Slotine and Li's passivity-based law;
* :class:`FrictionCompensated` — any of them plus a friction model fed forward on q̇_d;
* :class:`TorqueLimited` — any of them behind effort limits (deprecated: use the actuator stage
  :class:`armtrack.actuators.Actuator`).
"""

from armtrack.controllers.backstepping import BacksteppingController
from armtrack.controllers.base import Controller
from armtrack.controllers.computed_torque import ComputedTorqueController, PDGravityController
from armtrack.controllers.feedforward import FrictionCompensated
from armtrack.controllers.saturation import TorqueLimited
from armtrack.controllers.slotine_li import SlotineLiController

__all__ = [
    "BacksteppingController",
    "ComputedTorqueController",
    "Controller",
    "FrictionCompensated",
    "PDGravityController",
    "SlotineLiController",
    "TorqueLimited",
]
