"""The arms a comparison runs on, each with its gains, effort limits and two references.

Every scheme is scored on the *evaluation* reference; the tuned column picks its parameter on
the *tuning* reference, a different motion, so that no number is scored on what it was tuned
on. Both runs start from rest (q̇(0) = 0, q̂(0) = q(0)) at the same position offset from their
own reference, ``start_offset`` = q(0) − q_d(0), so that the tuning run's start transient is of
the evaluation run's size (docs/compare.md, "Fair tuning"); the velocity offset −q̇_d(0) is
each reference's own. Built-in cases (:data:`CASES`):

* ``paper_arm`` — the paper's two-link arm; evaluation: Case 2, q_d = sin t;
  tuning: q_d = 0.2 + 0.7 sin(2π·0.3 t + 0.5); start offset 0 (evaluation from q(0) = 0,
  tuning from q(0) = 0.2 + 0.7 sin 0.5 ≈ 0.536 rad; q̇_d(0) = 1 and 1.16 rad/s).
  Λ1 = 2, K1 = 30 (the paper's). Effort limits 60 and 20 N·m (the URDF's 500 N·m is a
  placeholder; the ideal loop peaks at 78 and 24 N·m, so a torque limit acts in the transient).
* ``panda`` — Franka Panda, fingers locked; evaluation: 0.2 rad sinusoid at 0.25 Hz about the
  SRDF posture; tuning: 0.15 rad at 0.4 Hz, phase 0.3 rad; start offset 0.05 rad on every
  joint. Λ1 = 2, K1 = 30 diag M(q0) (the paper's K1 = 30 I is unstable at 1 kHz on the light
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
        start_offset: q(0) − q_d(0) ``(nv,)`` (rad), the same for both references; the runs
            start from rest (q̇(0) = 0) with q̂(0) = q(0) (:attr:`q0_evaluation`, :attr:`q0_tuning`).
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
    start_offset: np.ndarray
    t_final: float = 5.0
    settle_time: float = 2.5
    tuning_t_final: float = 2.0
    tuning_settle_time: float = 1.0

    @property
    def q0_evaluation(self) -> np.ndarray:
        """q(0) = q_d(0) + start_offset of the evaluation run ``(nv,)`` (rad)."""
        return self.evaluation.evaluate(0.0)[0] + self.start_offset

    @property
    def q0_tuning(self) -> np.ndarray:
        """q(0) = q_d(0) + start_offset of the tuning run ``(nv,)`` (rad): its own reference's
        start, at the evaluation run's offset."""
        return self.tuning.evaluate(0.0)[0] + self.start_offset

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
        start_offset=np.zeros(n),
    )


def _panda() -> RobotCase:
    robot = Robot.from_example("panda", locked_joints=PANDA_FINGERS)
    n = robot.nv
    posture = robot.to_coordinates(robot.reference_configuration())
    evaluation = Sinusoid(offset=posture, amplitude=np.full(n, 0.2), frequency=np.full(n, 0.25), phase=np.zeros(n))
    tuning = Sinusoid(offset=posture, amplitude=np.full(n, 0.15), frequency=np.full(n, 0.4), phase=np.full(n, 0.3))
    offset = np.full(n, 0.05)
    M0 = robot.mass_matrix(robot.to_configuration(evaluation.evaluate(0.0)[0] + offset))
    return RobotCase(
        name="panda",
        robot=robot,
        Lambda1=Gain.of(PAPER_LAMBDA1, n, "Lambda1"),
        K1=Gain.of(PAPER_K1 * np.diag(M0), n, "K1"),
        effort_limits=robot.effort_limits,
        evaluation=evaluation,
        tuning=tuning,
        start_offset=offset,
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
