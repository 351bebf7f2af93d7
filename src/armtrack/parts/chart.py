"""Joint coordinates θ ``(N, nv)`` ↔ configurations q ``(N, nq)`` for many runs at once.

The batch forms of plants, observers and controllers hold states as joint coordinates θ
(one unwrapped angle per continuous joint); Pinocchio takes configurations, in which a
continuous joint stores ``(cos θ, sin θ)``. Differences of continuous joints are wrapped to
[−π, π).
"""

from __future__ import annotations

import numpy as np

from armtrack.robot import Robot


class JointChart:
    """θ ↔ q for a robot, vectorised over runs (first axis)."""

    def __init__(self, robot: Robot) -> None:
        self.nq, self.nv = robot.nq, robot.nv
        cont = [j for j in robot.joints if j.kind == "continuous"]
        plain = [j for j in robot.joints if j.kind != "continuous"]
        #: θ and q are the same numbers (no continuous joint, zero neutral)
        self.identity = not cont and not np.any(robot.neutral())
        self.cont_v = np.array([j.idx_v for j in cont], dtype=int)
        self.cos_q = np.array([j.idx_q for j in cont], dtype=int)
        self.plain_v = np.array([j.idx_v for j in plain], dtype=int)
        self.plain_q = np.array([j.idx_q for j in plain], dtype=int)
        self.neutral_plain = robot.neutral()[self.plain_q]

    def configuration(self, theta: np.ndarray) -> np.ndarray:
        """q ``(N, nq)`` for θ ``(N, nv)`` (θ itself when :attr:`identity`)."""
        if self.identity:
            return theta
        q = np.empty((theta.shape[0], self.nq))
        q[:, self.plain_q] = theta[:, self.plain_v] + self.neutral_plain
        ang = theta[:, self.cont_v]
        q[:, self.cos_q] = np.cos(ang)
        q[:, self.cos_q + 1] = np.sin(ang)
        return q

    def coordinates(self, q: np.ndarray) -> np.ndarray:
        """θ ``(N, nv)`` for configurations q ``(N, nq)``, continuous joints in (−π, π] (as
        ``Robot.to_coordinates`` row by row)."""
        q = np.asarray(q, dtype=float)
        if self.identity:
            return q.copy()
        theta = np.empty((q.shape[0], self.nv))
        theta[:, self.plain_v] = q[:, self.plain_q] - self.neutral_plain
        theta[:, self.cont_v] = np.arctan2(q[:, self.cos_q + 1], q[:, self.cos_q])
        return theta

    def wrap(self, d: np.ndarray) -> np.ndarray:
        """``d`` with continuous-joint entries wrapped to [−π, π) (in place; returns ``d``)."""
        if self.cont_v.size:
            c = d[..., self.cont_v]
            d[..., self.cont_v] = (c + np.pi) % (2 * np.pi) - np.pi
        return d
