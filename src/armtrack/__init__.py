"""armtrack: trajectory tracking control of robot manipulators from joint positions only.

The data flow of one run: :class:`Robot` (Pinocchio model) → a reference
:mod:`~armtrack.trajectories` → an :mod:`~armtrack.parts.observers` velocity observer → a
:mod:`~armtrack.parts.controllers` torque law → :func:`simulate` → :class:`SimulationResult` →
:mod:`~armtrack.plotting` / :mod:`~armtrack.viz`.
"""

from armtrack._version import __version__
from armtrack.errors import ArmtrackError, DivergenceError
from armtrack.gains import Gain, GainSet
from armtrack.parts.controllers import (
    BacksteppingController,
    ComputedTorqueController,
    Controller,
    PDGravityController,
    TorqueLimited,
)
from armtrack.parts.observers import DirtyDerivativeObserver, LinearVelocityObserver, ModelBasedObserver, Observer
from armtrack.parts.sensors.encoder import Encoder
from armtrack.reference import Reference
from armtrack.robot import Robot
from armtrack.simulation import BatchResult, Metrics, SimulationResult, simulate, simulate_batch
from armtrack.simulation.stability import SampledLoopWarning
from armtrack.trajectories import Trajectory, paper_case

__all__ = [
    "ArmtrackError",
    "BacksteppingController",
    "BatchResult",
    "ComputedTorqueController",
    "Controller",
    "DirtyDerivativeObserver",
    "DivergenceError",
    "Encoder",
    "Gain",
    "GainSet",
    "LinearVelocityObserver",
    "Metrics",
    "ModelBasedObserver",
    "Observer",
    "PDGravityController",
    "Reference",
    "Robot",
    "SampledLoopWarning",
    "SimulationResult",
    "TorqueLimited",
    "Trajectory",
    "__version__",
    "paper_case",
    "simulate",
    "simulate_batch",
]
