"""The arms a comparison runs on, each with its gains, effort limits and two references.

Every scheme is scored on the *evaluation* reference; the tuned column picks its parameter on
the *tuning* reference, a different motion, so that no number is scored on what it was tuned
on. Built-in cases (:data:`CASES`):

* ``paper_arm`` — the paper's two-link arm; evaluation: Case 2, q_d = sin t from
  q(0) = q̇(0) = 0; tuning: q_d = 0.2 + 0.7 sin(2π·0.3 t + 0.5), from rest at q = 0.
  Λ1 = 2, K1 = 30 (the paper's). Effort limits 60 and 20 N·m (the URDF's 500 N·m is a
  placeholder; the ideal loop peaks at 78 and 24 N·m, so a torque limit acts in the transient).
* ``panda`` — Franka Panda, fingers locked; evaluation: 0.2 rad sinusoid at 0.25 Hz about the
  SRDF posture, from 0.05 rad off it; tuning: 0.15 rad at 0.4 Hz, phase 0.3 rad, from the same
  offset. Λ1 = 2, K1 = 30 diag M(q0) (the paper's K1 = 30 I is unstable at 1 kHz on the light
  wrist); its URDF effort limits (87 and 12 N·m).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

import numpy as np

from armtrack._validation import did_you_mean
from armtrack.errors import UnknownNameError
from armtrack.gains import PAPER_K1, PAPER_LAMBDA1, Gain
from armtrack.robot import Robot
from armtrack.trajectories import Sinusoid, Trajectory, paper_case

PANDA_FINGERS = ("panda_finger_joint1", "panda_finger_joint2")


@dataclass(frozen=True, eq=False)
class RobotCase:
    """An arm with everything a comparison needs.

    Attributes:
        name: identifier.
        robot: the plant's (true) model.
        Lambda1, K1: the backstepping gains every scheme with a Λ1, K1 shares.
        effort_limits: τ_max ``(nv,)`` (N·m) for the torque-limit scenarios and the
            high-gain scheme's saturation.
        evaluation, tuning: the scored and the tuning references, joint coordinates.
        q0_evaluation, q0_tuning: initial joint coordinates ``(nv,)`` (q̇(0) = 0, q̂(0) = q(0)).
        t_final, settle_time: run length and start of the scored window (s), evaluation.
        tuning_t_final, tuning_settle_time: the same for the (shorter) tuning runs.
    """

    name: str
    robot: Robot
    Lambda1: Gain
    K1: Gain
    effort_limits: np.ndarray
    evaluation: Trajectory
    tuning: Trajectory
    q0_evaluation: np.ndarray
    q0_tuning: np.ndarray
    t_final: float = 5.0
    settle_time: float = 2.5
    tuning_t_final: float = 2.0
    tuning_settle_time: float = 1.0

    def reference(self, role: str) -> tuple[Trajectory, np.ndarray, float, float]:
        """``(trajectory, q0, t_final, settle_time)`` for ``role`` = ``"evaluation"`` or ``"tuning"``."""
        if role == "evaluation":
            return self.evaluation, self.q0_evaluation, self.t_final, self.settle_time
        return self.tuning, self.q0_tuning, self.tuning_t_final, self.tuning_settle_time


def _paper_arm() -> RobotCase:
    robot = Robot.paper_arm()
    n = robot.nv
    return RobotCase(
        name="paper_arm",
        robot=robot,
        Lambda1=Gain.of(PAPER_LAMBDA1, n, "Lambda1"),
        K1=Gain.of(PAPER_K1, n, "K1"),
        effort_limits=np.array([60.0, 20.0]),
        evaluation=paper_case(2),
        tuning=Sinusoid(
            offset=np.full(n, 0.2), amplitude=np.full(n, 0.7), frequency=np.full(n, 0.3), phase=np.full(n, 0.5)
        ),
        q0_evaluation=np.zeros(n),
        q0_tuning=np.zeros(n),
    )


def _panda() -> RobotCase:
    robot = Robot.from_example("panda", locked_joints=PANDA_FINGERS)
    n = robot.nv
    posture = robot.to_coordinates(robot.reference_configuration())
    evaluation = Sinusoid(offset=posture, amplitude=np.full(n, 0.2), frequency=np.full(n, 0.25), phase=np.zeros(n))
    tuning = Sinusoid(offset=posture, amplitude=np.full(n, 0.15), frequency=np.full(n, 0.4), phase=np.full(n, 0.3))
    q0 = posture + 0.05
    M0 = robot.mass_matrix(robot.to_configuration(q0))
    return RobotCase(
        name="panda",
        robot=robot,
        Lambda1=Gain.of(PAPER_LAMBDA1, n, "Lambda1"),
        K1=Gain.of(PAPER_K1 * np.diag(M0), n, "K1"),
        effort_limits=robot.effort_limits,
        evaluation=evaluation,
        tuning=tuning,
        q0_evaluation=q0,
        q0_tuning=tuning.evaluate(0.0)[0] + 0.05,
    )


CASES: dict[str, Callable[[], RobotCase]] = {"paper_arm": _paper_arm, "panda": _panda}
#: the moving joints of each case, known without loading it (to order the runs by cost)
SIZE: dict[str, int] = {"paper_arm": 2, "panda": 7}


@cache
def robot_case(name: str) -> RobotCase:
    """The built-in case ``name`` (built once per process)."""
    if name not in CASES:
        raise UnknownNameError(f"unknown robot '{name}'{did_you_mean(name, CASES)}; compare knows: {', '.join(CASES)}")
    return CASES[name]()
