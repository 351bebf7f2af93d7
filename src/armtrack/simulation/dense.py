"""Continuous-mode recording from the solver's dense output, in bulk.

The states at the output times are stored as the solver produces them (one evaluation of the
dense output per solver step, vectorised over the output times inside it); q̂̇ and τ of all the
recorded samples are then computed in one pass by the batch forms of the observer and the
controller (:meth:`~armtrack.parts.observers.Observer.start_batch`,
:meth:`~armtrack.parts.controllers.Controller.start_batch`), the recorded samples taking the place of
runs and their times passed as ``t`` ``(m,)``. The numbers are those of evaluating the parts one
sample at a time, to round-off. Where one of those batch forms would evaluate its part one sample
at a time in Python (the default batch forms) and the right-hand side ran compiled, the compiled
forms record instead, in one call (``ContinuousRhs.record``; the same numbers to round-off).
A controller with a state of its own (its state c follows the observer's in the ODE state) gives
its torques by ``torque_with(t, q, q̂̇, ref, c)`` at the recorded states, one sample at a time.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from armtrack.parts.controllers.base import Controller
from armtrack.parts.controllers.stateful import is_stateful
from armtrack.parts.observers.base import Observer
from armtrack.reference import Reference
from armtrack.robot import Robot
from armtrack.simulation.result import SimulationResult, robot_kinds


def _empty(robot: Robot, info: dict) -> SimulationResult:
    nv = robot.nv
    e = np.empty((0, nv))
    cont = tuple(j.kind == "continuous" for j in robot.joints)
    return SimulationResult(
        t=np.empty(0), q=e, v=e, q_hat=e, v_hat=e, q_ref=e, v_ref=e, a_ref=e, tau=e,
        joint_names=robot.joint_names, info=info, continuous_joints=cont, joint_kinds=robot_kinds(robot),
    )  # fmt: skip


class DenseRecorder:
    """Continuous-mode recording from the solver's dense output, in bulk: the states at the
    output times are stored as they come (one dense-output call per solver step), and q̂̇ and
    τ of all recorded samples are computed in one pass by the batch forms of the observer and
    the controller (:meth:`Observer.start_batch`, :meth:`Controller.start_batch`), with the
    recorded samples as the runs and their times as ``t``."""

    def __init__(self, loop, s0: np.ndarray, tau_max: np.ndarray | None, output_dt: float, compiled=None) -> None:
        self.loop, self.s0, self.tau_max, self.dt = loop, s0, tau_max, output_dt
        #: the compiled right-hand side, when the run used one (its ``record`` evaluates the parts)
        self.compiled = compiled
        self.ts: list[np.ndarray] = []
        self.ys: list[np.ndarray] = []
        self.saturated = 0

    def add(self, ts: np.ndarray, ys: np.ndarray) -> None:
        """States ``ys`` ``(dim, m)`` at the times ``ts`` ``(m,)``."""
        self.ts.append(np.array(ts, dtype=float))
        self.ys.append(np.array(ys, dtype=float))

    def result(self, robot: Robot, info: dict) -> SimulationResult:
        loop, nv = self.loop, robot.nv
        t = np.concatenate(self.ts) if self.ts else np.empty(0)
        if t.size == 0:
            return _empty(robot, info)
        Y = np.concatenate(self.ys, axis=1).T  # (m, dim)
        end = 2 * nv + loop.obs.tangent_size  # a stateful controller's state c follows the observer's
        x, v, s = Y[:, :nv], Y[:, nv : 2 * nv], Y[:, 2 * nv : end]
        ctrl = loop.ctrl
        theta = loop.theta0 + x
        th_d, v_d, a_d = loop.traj.evaluate_many(t)
        ref = Reference(np.asarray(th_d, dtype=float), v_d, a_d)
        if self.compiled is not None and self._one_at_a_time(robot):
            v_hat, tau, q_hat = np.empty((3, len(t), nv))
            th_d, v_d, a_d = (np.ascontiguousarray(r, dtype=float) for r in (th_d, v_d, a_d))
            self.compiled.record(np.ascontiguousarray(Y), th_d, v_d, a_d, loop.theta0, v_hat, tau, q_hat)
        else:
            v_hat, q_hat = self._observer(robot, t, x, v, s, theta, ref)
            if is_stateful(ctrl):
                tau = _stateful_torques(robot, ctrl, t, theta, v_hat, ref, Y[:, end:])
            else:
                tau = ctrl.start_batch([ctrl] * len(t), robot, self.dt).torque(t, theta, v_hat, ref)
        if self.tau_max is not None:
            tau = np.clip(tau, -self.tau_max, self.tau_max)
            self.saturated = int(np.count_nonzero(np.any(np.abs(tau) >= self.tau_max, axis=1)))
        cont = tuple(j.kind == "continuous" for j in robot.joints)
        return SimulationResult(
            t=t, q=theta, v=v.copy(), q_hat=q_hat, v_hat=v_hat,
            q_ref=ref.q, v_ref=v_d, a_ref=a_d, tau=tau, joint_names=robot.joint_names, info=info,
            continuous_joints=cont, joint_kinds=robot_kinds(robot),
        )  # fmt: skip

    def _one_at_a_time(self, robot: Robot) -> bool:
        """Whether the observer's or the controller's batch form is the default one (one sample at
        a time in Python), or the observer's state is larger than q̂ (recorded sample by sample)."""
        obs, ctrl = self.loop.obs, self.loop.ctrl
        return (
            obs.tangent_size != robot.nv
            or type(obs).start_batch is Observer.start_batch
            or type(ctrl).start_batch is Controller.start_batch
        )

    def _observer(self, robot: Robot, t, x, v, s, theta, ref) -> tuple[np.ndarray, np.ndarray]:
        """q̂̇ and q̂ (unwrapped) ``(m, nv)`` at the recorded samples."""
        obs, s0 = self.loop.obs, self.s0
        states = [obs.retract(s0, si) for si in s]
        if obs.tangent_size == robot.nv:  # the state is the position estimate: the batch form from q̂
            batch = obs.start_batch([obs] * len(t), robot, [obs.position(st) for st in states], self.dt)
            v_hat = batch.velocity(t, theta, ref, v) if batch.needs_plant_velocity else batch.velocity(t, theta, ref)
            return v_hat, theta - batch.position_error(theta)
        model, q0 = robot.model, self.loop.x0.q
        v_hat, q_hat = np.empty_like(theta), np.empty_like(theta)
        for i, st in enumerate(states):  # a larger state (e.g. q̂ and v̂): one sample at a time
            q = pin.integrate(model, q0, x[i])
            r = Reference(robot.to_configuration(ref.q[i]), ref.v[i], ref.a[i])
            if obs.needs_plant_velocity:
                v_hat[i] = obs.velocity(float(t[i]), q, r, st, plant_velocity=v[i])
            else:
                v_hat[i] = obs.velocity(float(t[i]), q, r, st)
            q_hat[i] = theta[i] - pin.difference(model, obs.position(st), q)
        return v_hat, q_hat


def _stateful_torques(robot: Robot, ctrl, t, theta, v_hat, ref: Reference, c: np.ndarray) -> np.ndarray:
    """τ ``(m, nv)`` (N·m) of a stateful controller at the recorded samples, one at a time, from
    their times t ``(m,)``, joint coordinates θ, estimates q̂̇, the reference of θ_d ``(m, nv)``
    and its recorded states c ``(m, state_size)``."""
    conf = robot.to_configuration
    tau = np.empty_like(v_hat)
    for i in range(len(t)):
        r = Reference(conf(ref.q[i]), ref.v[i], ref.a[i])
        tau[i] = ctrl.torque_with(float(t[i]), conf(theta[i]), v_hat[i], r, c[i])
    return tau
