"""Plants: the arm being controlled, with the effects the controller does not model.

* :class:`Plant` — the interface (state (q, q̇), held-torque step, forward dynamics, joints);
* :class:`PinocchioPlant` — rigid body (ABA) + damping, Coulomb friction, armature, disturbance.
"""

from armtrack.parts.plants.base import LoopedPlantBatch, Plant, PlantBatch, PlantRun
from armtrack.parts.plants.pinocchio import DEFAULT_FRICTION_VELOCITY, PinocchioPlant

__all__ = ["DEFAULT_FRICTION_VELOCITY", "LoopedPlantBatch", "PinocchioPlant", "Plant", "PlantBatch", "PlantRun"]
