"""The two modes of :func:`armtrack.simulate` over the same parts: the continuous ODE
(DOP853) and the sampled loop (the loop core of :mod:`armtrack.simulation.loop` on the parts'
per-run forms), with their recording and divergence checks."""

from __future__ import annotations

from itertools import repeat
from typing import Any

import numpy as np
import pinocchio as pin
from scipy.integrate import DOP853

from armtrack.errors import DivergenceError
from armtrack.parts.controllers.stateful import is_stateful
from armtrack.parts.plants import Plant
from armtrack.reference import Reference
from armtrack.robot import Robot
from armtrack.simulation import _validate, native
from armtrack.simulation import loop as core
from armtrack.simulation.dense import DenseRecorder
from armtrack.simulation.initial import InitialState, start_coordinates
from armtrack.simulation.result import SERIES, SimulationResult


class _Recorder:
    """Collects samples; rows are appended in time order."""

    def __init__(self) -> None:
        self.rows: dict[str, list[np.ndarray]] = {k: [] for k in SERIES}

    def add(self, **kw: np.ndarray | float) -> None:
        for k, val in kw.items():
            self.rows[k].append(np.array(val, dtype=float))

    def result(self, robot: Robot, info: dict) -> SimulationResult:
        nv = robot.nv
        arrays = {k: (np.array(v) if v else np.empty((0,) if k == "t" else (0, nv))) for k, v in self.rows.items()}
        cont = tuple(j.kind == "continuous" for j in robot.joints)
        return SimulationResult(**arrays, joint_names=robot.joint_names, info=info, continuous_joints=cont)


class Loop:
    """What both modes share: the reference in configuration form, recording, divergence."""

    def __init__(self, robot, trajectory, controller, observer, x0: InitialState, bound: float, plant: Plant):
        self.robot, self.traj, self.ctrl, self.obs, self.plant = robot, trajectory, controller, observer, plant
        self.model = robot.model
        self.data = robot.model.createData()
        self.neutral = robot.neutral()
        self.x0 = x0
        self.theta0 = start_coordinates(robot, trajectory, x0.q)
        self.bound = bound
        #: θ and q are the same numbers (nq == nv, zero neutral): q = θ, q0 ⊕ x = q0 + x
        self.flat = robot.nq == robot.nv and not np.any(self.neutral)

    def reference(self, t: float) -> tuple[Reference, np.ndarray]:
        th, v, a = self.traj.evaluate(t)
        return Reference(th if self.flat else pin.integrate(self.model, self.neutral, th), v, a), th

    def record(self, rec: _Recorder, t, q, x, v, state, ref, theta_ref, v_hat=None, tau=None):
        if v_hat is None:
            v_hat = self.obs.velocity(t, q, ref, state)
        if tau is None:
            tau = self.ctrl.torque(t, q, v_hat, ref)
        theta = self.theta0 + x
        # q̂ in unwrapped joint coordinates: θ − (q ⊖ q̂)
        q_hat = theta - pin.difference(self.model, self.obs.position(state), q)
        rec.add(t=t, q=theta, v=v, q_hat=q_hat, v_hat=v_hat, q_ref=theta_ref, v_ref=ref.v, a_ref=ref.a, tau=tau)

    def check(
        self, t: float, x: np.ndarray, v: np.ndarray, state: np.ndarray, rec: _Recorder, info: dict, hint: str
    ) -> None:
        bad_x = ~np.isfinite(x) | (np.abs(x) > 1e3 * max(1.0, self.bound))
        bad_v = ~np.isfinite(v) | (np.abs(v) > self.bound)
        bad_s = ~np.isfinite(state)
        if not (bad_x.any() or bad_v.any() or bad_s.any()):
            return
        names = self.robot.joint_names
        if bad_v.any():
            j = int(np.flatnonzero(bad_v)[0])
            what = f"joint '{names[j]}' velocity reached {v[j]:.3g} rad/s (bound {self.bound:g})"
        elif bad_x.any():
            j = int(np.flatnonzero(bad_x)[0])
            what = (
                f"joint '{names[j]}' moved {x[j]:.3g} rad from its initial position "
                f"(bound {1e3 * max(1.0, self.bound):g})"
            )
        else:
            j = None
            what = "the observer state became NaN/inf"
        partial = rec.result(self.robot, {**info, "diverged_at": t})
        raise DivergenceError(
            f"simulation diverged at t = {t:.4g} s: {what}. {hint} The samples computed up to then are "
            "in this error's .partial attribute.",
            time=t,
            joint=None if j is None else names[j],
            partial=partial,
        )


def continuous(loop: Loop, t_final, output_dt, rtol, atol, info, report, actuator=None) -> SimulationResult:
    robot = loop.robot
    nv = robot.nv
    obs, ctrl, plant = loop.obs, loop.ctrl, loop.plant
    q0 = loop.x0.q
    s0 = obs.initial_state(loop.x0.q_hat)
    tau_max = None if actuator is None else actuator.torque_limits(robot)
    c0 = _controller_state0(loop, s0)
    rhs = _python_rhs(loop, s0, tau_max, output_dt)
    # the same right-hand side in C++ when the parts have compiled forms (a stateful
    # controller has none: its state is integrated here)
    compiled, info["rhs"] = native.continuous_rhs(ctrl, obs, plant, tau_max, q0, s0)
    if compiled is not None and c0 is None:
        evaluate = loop.traj.evaluate

        def compiled_rhs(t: float, y: np.ndarray) -> np.ndarray:
            th, v_d, a_d = evaluate(t)
            return compiled(y, th, v_d, a_d)

        rhs = compiled_rhs

    y0 = np.concatenate([np.zeros(nv), loop.x0.v, np.zeros(obs.tangent_size), () if c0 is None else c0])
    # the loop's own right-hand side (plant, saturation and all) linearised at the start
    _validate.warn_if_stiff(lambda y: rhs(0.0, y), y0, t_final, stacklevel=3)
    n_out = round(t_final / output_dt)
    t_out = np.arange(n_out + 1) * output_dt
    t_out[-1] = min(t_out[-1], t_final)
    rec = DenseRecorder(loop, s0, tau_max, output_dt, obs.tangent_size)
    hint = "Try smaller gains, a smoother reference, or check the initial state."

    solver = DOP853(rhs, 0.0, y0, t_final, rtol=rtol, atol=atol)
    rec.add(t_out[:1], y0[:, None])
    k = 1
    while solver.status == "running":
        try:
            solver.step()
        except (ValueError, FloatingPointError) as exc:  # pragma: no cover - NaN inside pinocchio
            raise DivergenceError(
                f"simulation failed at t = {solver.t:.4g} s: {exc}. {hint}",
                time=solver.t,
                joint=None,
                partial=rec.result(robot, info),
            ) from exc
        y = solver.y
        x, v = y[:nv], y[nv : 2 * nv]
        if solver.status == "failed" or not np.all(np.isfinite(y)):
            loop.check(solver.t, np.full(nv, np.nan), v, y, rec, info, hint)
        loop.check(solver.t, x, v, y[2 * nv :], rec, info, hint)
        if k <= n_out and t_out[k] <= solver.t + 1e-12:
            # every output time inside this step, from one evaluation of the dense output
            end = int(np.searchsorted(t_out, solver.t + 1e-12, side="right"))
            ts = t_out[k:end]
            ys = solver.dense_output()(ts).reshape(len(y), len(ts))
            ys[:, ts >= solver.t] = solver.y[:, None]
            rec.add(ts, ys)
            k = end
        if report:
            report(solver.t / t_final)
    if c0 is not None and (rep := ctrl.report_state(solver.y[2 * nv + obs.tangent_size :])) is not None:
        info["controller"] = rep
    result = rec.result(robot, info)
    if actuator is not None:
        info["actuator"] = {
            **actuator.describe(robot),
            "saturated_fraction": rec.saturated / max(len(result.t), 1),
            "counted_over": "recorded samples",
        }
    return result


def _controller_state0(loop: Loop, s0: np.ndarray) -> np.ndarray | None:
    """A stateful controller's state at t = 0 (from q(0) and q̂̇(0)), or None for a stateless one."""
    if not is_stateful(loop.ctrl):
        return None
    q0, obs = loop.x0.q, loop.obs
    ref, _ = loop.reference(0.0)
    v_hat = obs.velocity(0.0, q0, ref, s0, plant_velocity=loop.x0.v) if obs.needs_plant_velocity else None
    if v_hat is None:
        v_hat = obs.velocity(0.0, q0, ref, s0)
    return np.asarray(loop.ctrl.initial_state(q0, v_hat), dtype=float)


def _python_rhs(loop: Loop, s0: np.ndarray, tau_max, output_dt: float):
    """``rhs(t, y)`` of y = [x, q̇, s, c]: q = q0 ⊕ x, the observer state s0 ⊕ s and, for a
    stateful controller, its state c (integrated by ``state_derivative``; absent otherwise)."""
    robot, model, obs, ctrl, plant = loop.robot, loop.model, loop.obs, loop.ctrl, loop.plant
    nv, m, q0, needs_v = robot.nv, obs.tangent_size, loop.x0.q, obs.needs_plant_velocity
    velocity, derivative, dynamics = obs.velocity, obs.derivative, plant.forward_dynamics
    stateful = is_stateful(ctrl)
    # the controller's per-run form: the same numbers as ctrl.torque, leaner for nq == nv
    torque = ctrl.torque_with if stateful else ctrl.start(output_dt).torque

    def rhs(t: float, y: np.ndarray) -> np.ndarray:
        x, v, s = y[:nv], y[nv : 2 * nv], y[2 * nv : 2 * nv + m]
        q = q0 + x if loop.flat else pin.integrate(model, q0, x)
        state = obs.retract(s0, s)
        ref, _ = loop.reference(t)
        v_hat = velocity(t, q, ref, state, plant_velocity=v) if needs_v else velocity(t, q, ref, state)
        if not stateful:
            tau = torque(t, q, v_hat, ref)
            if tau_max is not None:
                tau = np.clip(tau, -tau_max, tau_max)
            return np.concatenate([v, dynamics(t, q, v, tau), derivative(t, q, ref, state, tau, v_hat=v_hat)])
        c = y[2 * nv + m :]
        tau = torque(t, q, v_hat, ref, c)
        if tau_max is not None:
            tau = np.clip(tau, -tau_max, tau_max)
        dc = ctrl.state_derivative(t, q, v_hat, ref, c, tau)
        return np.concatenate([v, dynamics(t, q, v, tau), derivative(t, q, ref, state, tau, v_hat=v_hat), dc])

    return rhs


def sampled(loop: Loop, grid, rate, substeps, info, report, sensor=None, actuator=None, refs=None) -> SimulationResult:
    """The sampled loop of :mod:`armtrack.simulation.loop` with the per-run forms of the parts;
    ``refs``: (θ_d, q̇_d, q̈_d) ``(n_steps + 1, nv)`` at t_k = k h if already evaluated."""
    robot, model = loop.robot, loop.model
    h, n_steps, every = grid
    ts = np.arange(n_steps + 1) * h
    th_d, v_d, a_d = loop.traj.evaluate_many(ts) if refs is None else refs
    flat = robot.nq == robot.nv and not np.any(loop.neutral)
    series = _Series(robot, n_steps // every + 1, th_d[::every], v_d[::every], a_d[::every])
    hint = (
        f"A sampled loop at {rate:g} Hz can be unstable when K1/m_m or L_d is large against the rate: "
        "raise the rate, lower the gains (e.g. K1 scaled by the diagonal of M(q0)), or check with "
        "the sampled-loop analysis in armtrack.analysis."
    )
    plan, why = native.choose(
        robot, [loop.ctrl], [loop.obs], loop.plant, sensor, actuator, h, substeps, every, loop.bound
    )
    info["sample_period"] = native.describe(plan, why)
    if plan is not None:
        q_d = th_d if flat else np.array([pin.integrate(model, loop.neutral, th) for th in th_d])
        return sampled_compiled(loop, plan, (q_d, v_d, a_d), n_steps, h, series, info, hint)
    q_d = th_d if flat else (pin.integrate(model, loop.neutral, th) for th in th_d)
    # Reference(q_d, q̇_d, q̈_d) per sample, made lazily at C speed (a NamedTuple is a tuple)
    refs = map(tuple.__new__, repeat(Reference), zip(q_d, v_d, a_d, strict=True))
    parts = core.Parts(
        observer=loop.obs.start(loop.x0.q_hat, h),
        controller=loop.ctrl.start(h),
        plant=loop.plant.start(h, substeps),
        sensor=None if sensor is None else sensor.start(robot),
        actuator=None if actuator is None or actuator.is_identity else actuator.start(robot, h),
    )
    if is_stateful(parts.controller):  # its own series (e.g. a disturbance estimate), every recorded row
        series.extras = lambda rows: {k: v[::every][:rows] for k, v in parts.controller.series().items()}
    theta0, q0 = loop.theta0, loop.x0.q
    T, Q, V, QH, VH, TAU = series.t, series.q, series.v, series.q_hat, series.v_hat, series.tau
    B2 = loop.bound**2
    X = 1e3 * max(1.0, loop.bound)
    X2, inf = X**2, np.inf
    x = np.zeros(robot.nv)  # q ⊖ q0 summed over the periods (unwrapped), when not flat

    position = parts.observer.position
    if flat:  # θ = q and x = q − q0: nothing to accumulate

        def record(row, t, q, v, obs, v_hat, tau) -> None:
            T[row] = t
            Q[row], V[row], QH[row], VH[row], TAU[row] = q, v, position(), v_hat, tau
            series.n = row + 1

        Q2 = max(X - float(np.linalg.norm(q0)), 0.0) ** 2  # ‖q‖ ≤ X − ‖q0‖ implies ‖q − q0‖ ≤ X

        def monitor(t, q, v, dx, obs) -> None:
            # ‖v‖² ≤ B² implies every |v_j| ≤ B (and finiteness); the exact per-joint test runs
            # only when this cheap one fails
            s = obs.state
            if not (v.dot(v) <= B2 and q.dot(q) <= Q2 and s.dot(s) < inf):
                x = q - q0
                if not (v.dot(v) <= B2 and x.dot(x) <= X2 and s.dot(s) < inf):
                    _finish(info, parts)
                    loop.check(t, x, v, s, series, info, hint)

    else:

        def record(row, t, q, v, obs, v_hat, tau) -> None:
            theta = theta0 + x
            T[row] = t
            Q[row], V[row], VH[row], TAU[row] = theta, v, v_hat, tau
            # q̂ in unwrapped joint coordinates: θ − (q ⊖ q̂)
            QH[row] = theta - pin.difference(model, obs.position(), q)
            series.n = row + 1

        def monitor(t, q, v, dx, obs) -> None:
            x[:] += dx
            s = obs.state
            if not (v.dot(v) <= B2 and x.dot(x) <= X2 and s.dot(s) < inf):
                _finish(info, parts)
                loop.check(t, x, v, s, series, info, hint)

    core.run(parts, refs, loop.x0.q.copy(), loop.x0.v.copy(), h, n_steps, every, record, monitor, report=report)
    _finish(info, parts)
    return series.result(robot, info)


def sampled_compiled(loop: Loop, plan, refs, n_steps, h, series: _Series, info, hint) -> SimulationResult:
    """The same periods by the compiled parts (:mod:`armtrack.simulation.native`), one run."""
    robot, x0 = loop.robot, loop.x0
    rows = series.q.shape[0]
    out = {k: getattr(series, k)[None] for k in ("q", "v", "q_hat", "v_hat", "tau")}
    res = native.run(plan, robot, refs, x0.q[None], x0.v[None], x0.q_hat[None], loop.theta0[None], n_steps, out=out)
    c = res.counters
    series.n = c["rows"][0]
    series.t[:] = np.arange(rows) * (plan.spec.every * h)
    for what, rep in (
        ("sensor", native.sensor_report(plan, c, 0)),
        ("actuator", native.actuator_report(plan, robot, c, 0)),
    ):
        if rep is not None:
            info[what] = rep
    k = c["diverged_step"][0]
    if k >= 0:
        loop.check((k + 1) * h, res.x_end[0], res.v_end[0], res.state_end[0], series, info, hint)
    return series.result(robot, info)


def _finish(info: dict, parts: core.Parts) -> None:
    """Store what the sensor and actuator stages did in ``info``."""
    info.update(parts.reports())


class _Series:
    """Preallocated recording of the sampled loop: rows ``0 … n − 1`` are filled in time order.

    ``q``/``q_hat`` rows hold joint coordinates; ``q_ref``, ``v_ref``, ``a_ref`` are the
    reference at the recorded samples, known before the loop.
    """

    def __init__(self, robot: Robot, rows: int, q_ref: np.ndarray, v_ref: np.ndarray, a_ref: np.ndarray) -> None:
        self.n = 0
        self.t = np.empty(rows)
        self.q, self.v, self.q_hat, self.v_hat, self.tau = np.empty((5, rows, robot.nv))
        self.refs = q_ref, v_ref, a_ref
        #: ``extras(rows)`` → the controller's own series of the recorded rows (or None)
        self.extras: Any = None

    def result(self, robot: Robot, info: dict) -> SimulationResult:
        """The rows recorded so far (also the ``partial`` of a divergence, via :meth:`Loop.check`)."""
        n = self.n
        # read-only views of the recording: the result takes them without a copy (the loop
        # writes no further row once a result is made: at the end, or at a divergence)
        t, q, v, q_hat, v_hat, tau, q_ref, v_ref, a_ref = (
            _read_only(a[:n]) for a in (self.t, self.q, self.v, self.q_hat, self.v_hat, self.tau, *self.refs)
        )
        cont = tuple(j.kind == "continuous" for j in robot.joints)
        return SimulationResult(
            t=t,
            q=q,
            v=v,
            q_hat=q_hat,
            v_hat=v_hat,
            q_ref=q_ref,
            v_ref=v_ref,
            a_ref=a_ref,
            tau=tau,
            joint_names=robot.joint_names,
            info=info,
            continuous_joints=cont,
            extra={} if self.extras is None else self.extras(n),
        )


def _read_only(a: np.ndarray) -> np.ndarray:
    """A read-only float64 view of ``a`` (a copy if it is not float64)."""
    view = np.asarray(a, dtype=float).view()
    view.setflags(write=False)
    return view
