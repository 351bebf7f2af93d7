"""armtrack's exceptions: one base, :class:`ArmtrackError`, and specific subclasses.

Every subclass also derives from the matching built-in exception, so callers may catch
either ``ArmtrackError`` (anything armtrack refused) or the built-in (``ValueError``,
``FileNotFoundError`` …). Messages say what was received, what was expected and how to
fix it.
"""

from __future__ import annotations

from typing import Any


class ArmtrackError(Exception):
    """Base class of every error armtrack raises on purpose."""


class ArmtrackFileNotFoundError(ArmtrackError, FileNotFoundError):
    """A file the user named (URDF, mesh, CSV, experiment file) does not exist."""


class URDFParseError(ArmtrackError, ValueError):
    """A URDF file is not well-formed XML or lacks a required element."""


class DynamicsLintError(ArmtrackError, ValueError):
    """A URDF's inertial data cannot give a positive-definite mass matrix."""


class PlantMismatchError(ArmtrackError, ValueError):
    """A second plant (MuJoCo) compiles the URDF into different dynamics than Pinocchio's."""


class MissingDependencyError(ArmtrackError, ImportError):
    """An optional dependency (an extra such as ``armtrack[mujoco]``) is not installed."""


class ModelMismatchError(ArmtrackError, ValueError):
    """The model Pinocchio built differs from the numbers written in the robot's file."""


class UnsafePathError(ArmtrackError, PermissionError):
    """A path named inside a robot file points outside the folders it may be read from."""


class UnsupportedRobotError(ArmtrackError, ValueError):
    """The model is not a fixed-base serial/tree arm of revolute, continuous or prismatic joints."""


class UnknownNameError(ArmtrackError, LookupError):
    """An unknown robot, joint, trajectory family or option name."""


class ShapeError(ArmtrackError, ValueError):
    """An array has the wrong shape."""


class NonFiniteError(ArmtrackError, ValueError):
    """An array contains NaN or infinity."""


class InvalidConfigurationError(ArmtrackError, ValueError):
    """A configuration vector is not on the robot's configuration manifold."""


class GainError(ArmtrackError, ValueError):
    """A gain is not a symmetric positive-definite matrix of the right size."""


class TrajectoryError(ArmtrackError, ValueError):
    """A reference trajectory is ill-defined or does not fit the robot."""


class ConfigError(ArmtrackError, ValueError):
    """An experiment file or command-line specification is invalid."""


class PartDeclarationError(ArmtrackError, TypeError):
    """A part offered to the registry does not declare its parameters and their kinds."""


class ArgumentError(ArmtrackError, TypeError):
    """A function was called with a keyword argument it does not take."""


class OverwriteError(ArmtrackError, FileExistsError):
    """A file that armtrack did not write would be overwritten."""


class OutputError(ArmtrackError, OSError):
    """A file could not be written (a full disk, a quota, an I/O error) after the work began.

    Nothing is left half-written: the temporary file is removed and the file of that name, if
    any, is kept as it was.

    Attributes:
        reason: the operating system's words (``"No space left on device"``).
    """

    reason: str = ""


class FolderInUseError(ArmtrackError, BlockingIOError):
    """Another armtrack command holds the output folder (its lock); two never share one."""


class ConditionError(ArmtrackError, ValueError):
    """A structural property the method relies on does not hold for this robot."""


class ViewerError(ArmtrackError, RuntimeError):
    """The meshcat viewer server could not be started or does not answer."""


class DivergenceError(ArmtrackError, RuntimeError):
    """A simulation produced NaN/inf or left its state bound.

    Attributes:
        time: simulated time (s) at which the divergence was detected.
        joint: name of the first offending joint, or ``None``.
        partial: the :class:`~armtrack.simulation.SimulationResult` computed up to then.
    """

    def __init__(self, message: str, *, time: float, joint: str | None, partial: Any) -> None:
        super().__init__(message)
        self.time = time
        self.joint = joint
        self.partial = partial


__all__ = [
    "ArgumentError",
    "ArmtrackError",
    "ArmtrackFileNotFoundError",
    "ConditionError",
    "ConfigError",
    "DivergenceError",
    "DynamicsLintError",
    "FolderInUseError",
    "GainError",
    "InvalidConfigurationError",
    "MissingDependencyError",
    "ModelMismatchError",
    "NonFiniteError",
    "OutputError",
    "OverwriteError",
    "PartDeclarationError",
    "PlantMismatchError",
    "ShapeError",
    "TrajectoryError",
    "URDFParseError",
    "UnknownNameError",
    "UnsafePathError",
    "UnsupportedRobotError",
    "ViewerError",
]
