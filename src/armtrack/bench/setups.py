"""The bench's scenarios (the paper's arm and the Panda, with their references and gains) and the
reference it is measured against: :func:`bare_loop`, a hand-written sampled loop doing the same
arithmetic as :func:`armtrack.simulate`."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from armtrack.errors import ConfigError
from armtrack.gains import Gain
from armtrack.parts.controllers import BacksteppingController
from armtrack.parts.observers import LinearVelocityObserver
from armtrack.reference import Reference
from armtrack.robot import Robot
from armtrack.trajectories import Sinusoid, Trajectory, paper_case

Log = Callable[[str], None]

PANDA_LOCKED = ("panda_finger_joint1", "panda_finger_joint2")
#: the plant effects of the friction rows: damping b (N·m·s/rad), Coulomb f_c (N·m), v_s (rad/s)
FRICTION = {"damping": 0.1, "friction": 0.3, "friction_velocity": 0.05}


@dataclass(frozen=True)
class Setup:
    """One benchmark scenario: robot, reference, gains (Λ1, K1, L_d) and initial joint coordinates."""

    name: str
    robot: Robot
    trajectory: Trajectory
    Lambda1: Any
    K1: Any
    L_d: Any
    q0: np.ndarray

    def controller(self, form: str = "auto") -> BacksteppingController:
        return BacksteppingController(self.robot, self.Lambda1, self.K1, form=form)

    def observer(self) -> LinearVelocityObserver:
        return LinearVelocityObserver(self.robot, self.L_d)

    def diagonal_gains(self) -> tuple[np.ndarray, ...]:
        """Λ1, K1, L_d as per-joint diagonals ``(nv,)``, as a hand-written loop would hold them."""
        out = []
        for value, name in ((self.Lambda1, "Lambda1"), (self.K1, "K1"), (self.L_d, "L_d")):
            g = Gain.of(value, self.robot.nv, name)
            if not g.is_diagonal:
                raise ConfigError(f"benchmark setup '{self.name}': {name} must be diagonal for the bare loop")
            out.append(g.diagonal)
        return tuple(out)


def paper_setup() -> Setup:
    """The paper's arm, Case 2 (q_d = sin t), the paper's gains, q(0) = 0."""
    robot = Robot.paper_arm()
    return Setup("paper arm", robot, paper_case(2), 2.0, 30.0, 30.0, np.zeros(robot.nv))


def panda_setup() -> Setup:
    """The Panda (fingers locked) on sinusoids of 0.2 rad about its SRDF posture, from 0.1 rad off.

    The paper's K1 = 30 makes the 1 kHz sampled loop diverge on this arm (the smallest
    eigenvalue of M at the posture is ≈ 0.0065 kg·m², so K1/m_m ≈ 4600 /s against a 1 ms
    period); K1 = 30 · diag(M) at the posture (N·m·s/rad) with Λ1 = 2, L_d = 30 is stable.
    """
    robot = Robot.from_example("panda", locked_joints=PANDA_LOCKED)
    q_ref = robot.reference_configuration()
    theta = robot.to_coordinates(q_ref)
    traj = Sinusoid(offset=theta, amplitude=np.full(robot.nv, 0.2), frequency=np.linspace(0.2, 0.5, robot.nv))
    K1 = 30.0 * np.diag(robot.mass_matrix(q_ref))
    return Setup("panda", robot, traj, 2.0, K1, 30.0, theta + 0.1)


def bare_loop(
    model: pin.Model,
    trajectory: Trajectory,
    Lambda1: np.ndarray,
    K1: np.ndarray,
    L_d: np.ndarray,
    q0: np.ndarray,
    t_final: float = 10.0,
    rate: float = 1000.0,
    friction: dict[str, float] | None = None,
) -> dict[str, np.ndarray]:
    """The sampled closed loop written plainly against Pinocchio, as a user would (nq == nv).

    Per sample: observer (15) q̂̇ = q̇_d + L_d (q − q̂); torque (14) with M by CRBA, C by
    ``computeCoriolisMatrix`` and G; forward-Euler observer step q̂ += h q̂̇; one classical RK4
    step of q̈ = ABA(q, q̇, τ) with τ held. Gains are diagonal, given as scalars or per-joint
    vectors ``(nv,)`` (elementwise products, as a user with diagonal gains writes them);
    q(0) = ``q0``, q̇(0) = 0, q̂(0) = q0 (Pinocchio's Python ``crba`` returns M symmetric). With
    ``friction`` (keys of :data:`FRICTION`) each ABA call gets τ − b q̇ − f_c tanh(q̇/v_s).
    Returns the recorded ``q, v, q_hat, v_hat, tau`` ``(T, nv)``.
    """
    data = model.createData()
    h = 1.0 / rate
    n = round(t_final * rate)
    q_d, v_d, a_d = trajectory.evaluate_many(np.arange(n + 1) * h)
    out = {k: np.empty((n + 1, model.nv)) for k in ("q", "v", "q_hat", "v_hat", "tau")}
    q, v, q_hat = q0.copy(), np.zeros(model.nv), q0.copy()
    for k in range(n + 1):
        v_hat = v_d[k] + L_d * (q - q_hat)
        z1 = q - q_d[k]
        v_r = v_d[k] - Lambda1 * z1
        M = pin.crba(model, data, q)
        C = pin.computeCoriolisMatrix(model, data, q, v_hat)
        G = pin.computeGeneralizedGravity(model, data, q)
        tau = M @ a_d[k] + C @ v_r - z1 - K1 * (v_hat - v_r) + G
        out["q"][k], out["v"][k], out["q_hat"][k], out["v_hat"][k], out["tau"][k] = q, v, q_hat, v_hat, tau
        if k == n:
            break
        q_hat = q_hat + h * v_hat
        if friction is None:
            t1 = t2 = t3 = t4 = tau
        else:
            b, fc, vs = friction["damping"], friction["friction"], friction["friction_velocity"]
            t1 = tau - b * v - fc * np.tanh(v / vs)
        a1 = pin.aba(model, data, q, v, t1)
        v2 = v + 0.5 * h * a1
        if friction is not None:
            t2 = tau - b * v2 - fc * np.tanh(v2 / vs)
        a2 = pin.aba(model, data, q + 0.5 * h * v, v2, t2)
        v3 = v + 0.5 * h * a2
        if friction is not None:
            t3 = tau - b * v3 - fc * np.tanh(v3 / vs)
        a3 = pin.aba(model, data, q + 0.5 * h * v2, v3, t3)
        v4 = v + h * a3
        if friction is not None:
            t4 = tau - b * v4 - fc * np.tanh(v4 / vs)
        a4 = pin.aba(model, data, q + h * v3, v4, t4)
        q = q + h / 6 * (v + 2 * v2 + 2 * v3 + v4)
        v = v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
    return out


def random_states(setup: Setup, n: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray, Reference, np.ndarray]]:
    """``n`` random (q, q̂̇, reference, q̂) near the setup's reference, fixed seed."""
    robot, rng = setup.robot, np.random.default_rng(seed)
    ts = rng.uniform(0.0, 10.0, n)
    th_d, v_d, a_d = setup.trajectory.evaluate_many(ts)
    out = []
    for k in range(n):
        theta = th_d[k] + rng.normal(scale=0.05, size=robot.nv)
        q = robot.to_configuration(theta)
        q_hat = robot.to_configuration(theta + rng.normal(scale=0.01, size=robot.nv))
        ref = Reference(robot.to_configuration(th_d[k]), v_d[k], a_d[k])
        out.append((q, v_d[k] + rng.normal(scale=0.1, size=robot.nv), ref, q_hat))
    return out
