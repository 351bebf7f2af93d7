"""The actuator stage of the sampled loop: delay, torque-rate limit and saturation of the drives."""

from armtrack.parts.actuators.actuator import URDF_LIMITS, Actuator, ActuatorRun

__all__ = ["URDF_LIMITS", "Actuator", "ActuatorRun"]
