"""The two modes of :func:`armtrack.simulate` over the same parts: the continuous ODE
(:class:`~armtrack.simulation.period.ContinuousRhs` integrated by DOP853) and the sampled loop
(:func:`armtrack.simulation.loop.run` of the parts' per-run
:class:`~armtrack.simulation.period.Period`), with their recording and divergence checks."""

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
from armtrack.simulation.period import ContinuousRhs, Period
from armtrack.simulation.result import SimulationResult, robot_kinds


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

    def check(self, t: float, x: np.ndarray, v: np.ndarray, state: np.ndarray, rec: Any, info: dict, hint: str) -> None:
        """Raise :class:`DivergenceError` (its ``partial``: ``rec.result(robot, info)``, the samples
        recorded so far) when x, q̇ or the observer state left their bounds or are not finite."""
        bad_x = ~np.isfinite(x) | (np.abs(x) > 1e3 * max(1.0, self.bound))
        bad_v = ~np.isfinite(v) | (np.abs(v) > self.bound)
        bad_s = ~np.isfinite(state)
        if not (bad_x.any() or bad_v.any() or bad_s.any()):
            return
        names, units = self.robot.joint_names, self.robot.units
        if bad_v.any():
            j = int(np.flatnonzero(bad_v)[0])
            what = f"joint '{names[j]}' velocity reached {v[j]:.3g} {units.joint(j, 'velocity')} (bound {self.bound:g})"
        elif bad_x.any():
            j = int(np.flatnonzero(bad_x)[0])
            what = (
                f"joint '{names[j]}' moved {x[j]:.3g} {units.joint(j)} from its initial position "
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
    """The continuous loop (:class:`~armtrack.simulation.period.ContinuousRhs`, or its compiled
    form) integrated by DOP853 from t = 0 to ``t_final`` (s), recorded every ``output_dt`` (s)."""
    robot, nv, obs = loop.robot, loop.robot.nv, loop.obs
    s0 = obs.initial_state(loop.x0.q_hat)
    tau_max = None if actuator is None else actuator.torque_limits(robot)
    c0 = _controller_state0(loop, s0)
    rhs, compiled = _continuous_rhs(loop, s0, tau_max, output_dt, info)
    y0 = np.concatenate([np.zeros(nv), loop.x0.v, np.zeros(obs.tangent_size), () if c0 is None else c0])
    # the loop's own right-hand side (plant, saturation and all) linearised at the start
    _validate.warn_if_stiff(lambda y: rhs(0.0, y), y0, t_final, stacklevel=3)
    rec = DenseRecorder(loop, s0, tau_max, output_dt, compiled)
    solver = DOP853(rhs, 0.0, y0, t_final, rtol=rtol, atol=atol)
    rec.add(np.zeros(1), y0[:, None])
    _integrate(loop, solver, rec, t_final, output_dt, info, report)
    if c0 is not None and (rep := loop.ctrl.report_state(solver.y[2 * nv + obs.tangent_size :])) is not None:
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
    """A stateful controller's state c at t = 0 (from q(0) and q̂̇(0)), or None for a stateless one."""
    if not is_stateful(loop.ctrl):
        return None
    q0, obs = loop.x0.q, loop.obs
    ref, _ = loop.reference(0.0)
    if obs.needs_plant_velocity:
        v_hat = obs.velocity(0.0, q0, ref, s0, plant_velocity=loop.x0.v)
    else:
        v_hat = obs.velocity(0.0, q0, ref, s0)
    return np.asarray(loop.ctrl.initial_state(q0, v_hat), dtype=float)


def _continuous_rhs(loop: Loop, s0: np.ndarray, tau_max, output_dt: float, info: dict):
    """``rhs(t, y)`` of the state y = [x, q̇, s] (q = q0 ⊕ x, observer state s0 ⊕ s; a stateful
    controller's state c after them): the parts' :class:`~armtrack.simulation.period.ContinuousRhs`,
    or the same right-hand side in C++ when they have compiled forms (the reference is evaluated
    here either way), and the compiled right-hand side (or None) for the recorder;
    ``info["rhs"]`` says which."""
    model, obs, nv = loop.model, loop.obs, loop.robot.nv
    q0, flat, reference, retract = loop.x0.q, loop.flat, loop.reference, obs.retract
    if is_stateful(loop.ctrl):  # its state is integrated here, by its state_derivative
        compiled = None
        info["rhs"] = native.describe(None, f"the controller {type(loop.ctrl).__name__} has a state of its own")
        flow = ContinuousRhs(obs, loop.ctrl, loop.plant, tau_max).rhs
        end = 2 * nv + obs.tangent_size

        def stateful_rhs(t: float, y: np.ndarray) -> np.ndarray:
            x, v, s = y[:nv], y[nv : 2 * nv], y[2 * nv : end]
            q = q0 + x if flat else pin.integrate(model, q0, x)
            return flow(t, q, v, retract(s0, s), reference(t)[0], y[end:])

        return stateful_rhs, None
    compiled, info["rhs"] = native.continuous_rhs(loop.ctrl, obs, loop.plant, tau_max, q0, s0)
    if compiled is not None:
        evaluate = loop.traj.evaluate

        def compiled_rhs(t: float, y: np.ndarray) -> np.ndarray:
            th, v_d, a_d = evaluate(t)
            return compiled(y, th, v_d, a_d)

        return compiled_rhs, compiled
    # the controller's per-run form: the same numbers as ctrl.torque, leaner for nq == nv
    flow = ContinuousRhs(obs, loop.ctrl.start(output_dt), loop.plant, tau_max).rhs

    def python_rhs(t: float, y: np.ndarray) -> np.ndarray:
        x, v, s = y[:nv], y[nv : 2 * nv], y[2 * nv :]
        q = q0 + x if flat else pin.integrate(model, q0, x)
        return flow(t, q, v, retract(s0, s), reference(t)[0])

    return python_rhs, None


def _integrate(loop: Loop, solver, rec: DenseRecorder, t_final: float, output_dt: float, info: dict, report) -> None:
    """Step the solver to the end, checking for divergence after every step and recording the
    output times k·output_dt inside each step from one evaluation of its dense output."""
    robot, nv = loop.robot, loop.robot.nv
    n_out = round(t_final / output_dt)
    t_out = np.arange(n_out + 1) * output_dt
    t_out[-1] = min(t_out[-1], t_final)
    hint = "Try smaller gains, a smoother reference, or check the initial state."
    k = 1
    info["solver_stats"] = stats = {"steps": 0, "rhs_evaluations": 0}
    while solver.status == "running":
        try:
            solver.step()
            stats["steps"], stats["rhs_evaluations"] = stats["steps"] + 1, solver.nfev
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


def sampled(loop: Loop, grid, rate, substeps, info, report, sensor=None, actuator=None, refs=None) -> SimulationResult:
    """The sampled loop (:func:`armtrack.simulation.loop.run` of the parts' per-run
    :class:`~armtrack.simulation.period.Period`, or the compiled period); ``refs``: (θ_d, q̇_d,
    q̈_d) ``(n_steps + 1, nv)`` at t_k = k h if already evaluated."""
    robot, model = loop.robot, loop.model
    h, n_steps, every = grid
    ts = np.arange(n_steps + 1) * h
    th_d, v_d, a_d = loop.traj.evaluate_many(ts) if refs is None else refs
    series = _Series(robot, n_steps // every + 1, th_d[::every], v_d[::every], a_d[::every], every, h)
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
        q_d = th_d if loop.flat else np.array([pin.integrate(model, loop.neutral, th) for th in th_d])
        return sampled_compiled(loop, plan, (q_d, v_d, a_d), n_steps, h, series, info, hint)
    q_d = th_d if loop.flat else (pin.integrate(model, loop.neutral, th) for th in th_d)
    # Reference(q_d, q̇_d, q̈_d) per sample, made lazily at C speed (a NamedTuple is a tuple)
    refs = map(tuple.__new__, repeat(Reference), zip(q_d, v_d, a_d, strict=True))
    period = Period(
        observer=loop.obs.start(loop.x0.q_hat, h),
        controller=loop.ctrl.start(h),
        plant=loop.plant.start(h, substeps),
        sensor=None if sensor is None else sensor.start(robot),
        actuator=None if actuator is None or actuator.is_identity else actuator.start(robot, h),
    )
    if is_stateful(period.controller):  # its own series (e.g. a disturbance estimate), every recorded row
        series.extras = lambda rows: {k: v[::every][:rows] for k, v in period.controller.series().items()}
    make = _flat_watch if loop.flat else _chart_watch
    record, monitor = make(loop, period, series, info, hint)
    core.run(period, refs, loop.x0.q.copy(), loop.x0.v.copy(), h, n_steps, every, record, monitor, report=report)
    info.update(period.reports())
    series.stamp(n_steps * h)
    return series.result(robot, info)


def _flat_watch(loop: Loop, period: Period, series: _Series, info: dict, hint: str):
    """``(record, monitor)`` of a single run where θ = q and x = q − q0 (nothing to accumulate)."""
    Q, V, QH, VH, TAU = series.q, series.v, series.q_hat, series.v_hat, series.tau
    position, q0 = period.observer.position, loop.x0.q
    B2, X = loop.bound**2, 1e3 * max(1.0, loop.bound)
    X2, inf = X**2, np.inf
    Q2 = max(X - float(np.linalg.norm(q0)), 0.0) ** 2  # ‖q‖ ≤ X − ‖q0‖ implies ‖q − q0‖ ≤ X

    def record(row, t, q, v, obs, v_hat, tau) -> None:  # (row count and times: series.stamp)
        Q[row], V[row], QH[row], VH[row], TAU[row] = q, v, position(), v_hat, tau

    def monitor(t, q, v, dx, obs) -> None:
        # ‖v‖² ≤ B² implies every |v_j| ≤ B (and finiteness); the exact per-joint test runs
        # only when this cheap one fails
        s = obs.state
        if not (v.dot(v) <= B2 and q.dot(q) <= Q2 and s.dot(s) < inf):
            x = q - q0
            if not (v.dot(v) <= B2 and x.dot(x) <= X2 and s.dot(s) < inf):
                info.update(period.reports())
                series.stamp(t - series.h)  # the last sample taken: one period before t
                loop.check(t, x, v, s, series, info, hint)

    return record, monitor


def _chart_watch(loop: Loop, period: Period, series: _Series, info: dict, hint: str):
    """``(record, monitor)`` of a single run on a chart (nq > nv or a non-zero neutral): the
    unwrapped joint coordinates θ = θ0 + x, x the sum of the periods' displacements."""
    Q, V, QH, VH, TAU = series.q, series.v, series.q_hat, series.v_hat, series.tau
    model, theta0 = loop.model, loop.theta0
    B2, X2, inf = loop.bound**2, (1e3 * max(1.0, loop.bound)) ** 2, np.inf
    x = np.zeros(loop.robot.nv)  # q ⊖ q0 summed over the periods (unwrapped)

    def record(row, t, q, v, obs, v_hat, tau) -> None:  # (row count and times: series.stamp)
        theta = theta0 + x
        Q[row], V[row], VH[row], TAU[row] = theta, v, v_hat, tau
        # q̂ in unwrapped joint coordinates: θ − (q ⊖ q̂)
        QH[row] = theta - pin.difference(model, obs.position(), q)

    def monitor(t, q, v, dx, obs) -> None:
        x[:] += dx
        s = obs.state
        if not (v.dot(v) <= B2 and x.dot(x) <= X2 and s.dot(s) < inf):
            info.update(period.reports())
            series.stamp(t - series.h)  # the last sample taken: one period before t
            loop.check(t, x, v, s, series, info, hint)

    return record, monitor


def sampled_compiled(loop: Loop, plan, refs, n_steps, h, series: _Series, info, hint) -> SimulationResult:
    """The same periods by the compiled parts (:mod:`armtrack.simulation.native`), one run."""
    robot, x0 = loop.robot, loop.x0
    rows = series.q.shape[0]
    out = {k: getattr(series, k)[None] for k in ("q", "v", "q_hat", "v_hat", "tau")}
    stateful = is_stateful(loop.ctrl)  # its series or its final state comes back too, its report from it
    # a per-sample series (the disturbance observer's residual, replayed), or the state at the end
    replayed = stateful and hasattr(loop.ctrl, "replay")
    size = int(loop.ctrl.state_size) if stateful and not replayed else 0
    res = native.run(
        plan, robot, refs, x0.q[None], x0.v[None], x0.q_hat[None], loop.theta0[None], n_steps, out=out,
        residual=replayed, controller_state=size,
    )  # fmt: skip
    c = res.counters
    series.n = c["rows"][0]
    series.t[:] = np.arange(rows) * (plan.spec.every * h)
    if stateful:
        k = c["diverged_step"][0]
        samples = n_steps + 1 if k < 0 else k + 1  # the samples the run took (torques computed)
        if replayed:
            run = loop.ctrl.replay(h, res.residual[0, :samples])  # type: ignore[index]
            every = plan.spec.every
            series.extras = lambda n: {name: v[::every][:n] for name, v in run.series().items()}
        else:
            state = res.controller_state[0]  # type: ignore[index]
            run = loop.ctrl.compiled_run(h, state, c["controller_steps"][0], c["controller_events"][0])
        if (rep := run.report()) is not None:
            info["controller"] = rep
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


class _Series:
    """Preallocated recording of the sampled loop: rows ``0 … n − 1`` are filled in time order.

    ``q``/``q_hat`` rows hold joint coordinates; ``q_ref``, ``v_ref``, ``a_ref`` are the
    reference at the recorded samples, known before the loop.
    """

    def __init__(
        self, robot: Robot, rows: int, q_ref: np.ndarray, v_ref: np.ndarray, a_ref: np.ndarray, every: int, h: float
    ) -> None:
        self.n, self.every, self.h = 0, every, h
        self.t = np.empty(rows)
        self.q, self.v, self.q_hat, self.v_hat, self.tau = np.empty((5, rows, robot.nv))
        self.refs = q_ref, v_ref, a_ref
        #: ``extras(rows)`` → a stateful controller's own series of the recorded rows (or None)
        self.extras: Any = None

    def stamp(self, t: float) -> None:
        """The row count and times of what the Python loop recorded when its last sample was
        taken at t (s): the rows of samples k = 0, every, 2 every, … ≤ t/h, row j at
        (j every) h (the numbers the loop's k h are: the product of the same integer and h)."""
        self.n = round(t / self.h) // self.every + 1
        self.t[: self.n] = np.arange(self.n) * self.every * self.h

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
            joint_kinds=robot_kinds(robot),
            extra={} if self.extras is None else self.extras(n),
        )


def _read_only(a: np.ndarray) -> np.ndarray:
    """A read-only float64 view of ``a`` (a copy if it is not float64)."""
    view = np.asarray(a, dtype=float).view()
    view.setflags(write=False)
    return view
