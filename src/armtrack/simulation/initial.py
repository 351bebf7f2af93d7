"""The initial state of a closed-loop run (q0, q̇0, q̂0) and its joint coordinates."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

import armtrack._validation as _validation
from armtrack.robot import Robot
from armtrack.trajectories import Trajectory


@dataclass(frozen=True)
class InitialState:
    """(q0, q̇0, q̂0): configuration ``(nq,)``, velocity ``(nv,)``, position estimate ``(nq,)``."""

    q: np.ndarray
    v: np.ndarray
    q_hat: np.ndarray


def initial_state(
    robot: Robot, q0: object = None, v0: object = None, q_hat0: object = None, *, tag: str = ""
) -> InitialState:
    """Resolve the documented defaults: q0 = neutral (all joint coordinates 0), q̇0 = 0,
    q̂0 = q0. ``q0``/``q_hat0`` may be given as joint coordinates ``(nv,)`` or as
    configurations ``(nq,)``. ``tag`` is appended to the names in error messages (the batch
    engine passes ``"s[i]"``, so that they read ``q0s[i]``)."""

    def config(x: _validation.UserValue, name: str) -> np.ndarray:
        if np.shape(x) == (robot.nq,):
            return robot.check_q(x, name)
        return robot.to_configuration(_validation.vector(x, robot.nv, name, labels=robot.joint_names))

    q = robot.neutral() if q0 is None else config(q0, "q0" + tag)
    v = np.zeros(robot.nv) if v0 is None else robot.check_v(v0, "v0" + tag)
    q_hat = q.copy() if q_hat0 is None else config(q_hat0, "q_hat0" + tag)
    return InitialState(q, v, q_hat)


def start_coordinates(robot: Robot, trajectory: Trajectory, q0: np.ndarray) -> np.ndarray:
    """Joint coordinates of q0. A continuous joint's angle is only defined up to 2π; take the one
    nearest the reference's θ_d(0), so that recorded q and q_ref are not 2π apart."""
    theta = robot.to_coordinates(q0)
    cont = np.array([j.kind == "continuous" for j in robot.joints], dtype=bool)
    if cont.any():
        th_d0 = trajectory.evaluate(0.0)[0]
        near = th_d0 + robot.difference(robot.to_configuration(th_d0), q0)
        theta[cont] = near[cont]
    return theta
