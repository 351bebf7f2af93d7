"""Identification of the arm's own model from its position and torque logs (``armtrack identify``),
and the excitation that makes it possible (``armtrack excite``).

The data flow, one module per step: :mod:`~armtrack.identify.log` (read and check a log) →
:mod:`~armtrack.identify.filtering` (q̇, q̈ by zero-phase filtering; τ filtered alike) →
:mod:`~armtrack.identify.regressor` (τ = Y π: Pinocchio's joint-torque regressor plus friction,
rotor inertia and offset columns) → :mod:`~armtrack.identify.base` (base parameters by pivoted
QR) → :mod:`~armtrack.identify.estimate` (OLS, WLS, standard errors) →
:mod:`~armtrack.identify.consistent` (the physically consistent LMI fit) →
:mod:`~armtrack.identify.result` (the result, validation on another motion) →
:mod:`~armtrack.identify.urdf` and :mod:`~armtrack.identify.report` (``identified.urdf``,
``identification.json``, figures). :mod:`~armtrack.identify.excitation` designs the motion.

Typical use::

    from armtrack import Robot
    from armtrack.identify import identify, read_log
    robot = Robot.from_example("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    log = read_log("trajectory.csv", robot.joint_names)
    result = identify([log], robot)

The folder it writes is read back by :func:`armtrack.parts.identified.load_identified`
(``[model] identified = "DIR"``).
"""

from armtrack.identify.log import MotionLog, read_log
from armtrack.identify.pipeline import METHODS, IdentifySettings, identify
from armtrack.identify.regressor import ModelTerms, Regressor
from armtrack.identify.result import Identification, Validation

__all__ = [
    "METHODS",
    "Identification",
    "IdentifySettings",
    "ModelTerms",
    "MotionLog",
    "Regressor",
    "Validation",
    "identify",
    "read_log",
]
