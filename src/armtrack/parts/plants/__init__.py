"""Plants: the arm being controlled, with the effects the controller does not model.

* :class:`Plant` — the interface (state (q, q̇), held-torque step, forward dynamics, joints);
* :class:`PinocchioPlant` — rigid body (ABA) + damping, Coulomb friction, armature, disturbance
  (by default the URDF's ``<dynamics damping friction>``);
* :class:`IdealPlant` — the rigid body of eq. (1) alone (the paper's plant).
"""

from armtrack.parts.plants.base import LoopedPlantBatch, Plant, PlantBatch, PlantRun
from armtrack.parts.plants.pinocchio import DEFAULT_FRICTION_VELOCITY, IdealPlant, PinocchioPlant

__all__ = [
    "DEFAULT_FRICTION_VELOCITY",
    "IdealPlant",
    "LoopedPlantBatch",
    "PinocchioPlant",
    "Plant",
    "PlantBatch",
    "PlantRun",
]
