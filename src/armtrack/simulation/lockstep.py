"""The lockstep runner of :func:`armtrack.simulation.simulate_batch`: N runs through the sampled loop
(:func:`armtrack.simulation.loop.run`) on one :class:`~armtrack.simulation.period.Period` of the
parts' batch forms, with recording, divergence
(a diverged run is frozen and dropped) and the choice of the thread count."""

from __future__ import annotations

import time

import numpy as np

from armtrack.parts.chart import JointChart
from armtrack.reference import Reference
from armtrack.robot import Robot
from armtrack.simulation import loop as core
from armtrack.simulation import native
from armtrack.simulation.batch_result import BatchResult
from armtrack.simulation.period import Period
from armtrack.simulation.simulate import start_coordinates
from armtrack.trajectories import Trajectory


class ThreadChooser:
    """Picks the thread count of the parallel calls while the batch runs.

    With one candidate it is fixed. With several (the default: 1 and all cores) it times a
    block of :data:`BLOCK` steps with each, runs the faster for :data:`EXPLOIT` blocks, then
    times them again: OpenMP's static split of the runs over threads is fastest on an idle
    machine but stalls at every barrier when another process holds a core, and one thread
    is then faster. The results do not depend on the thread count (each run is computed
    by the same code whichever thread takes it).
    """

    BLOCK = 10
    EXPLOIT = 50

    def __init__(self, candidates: tuple[int, ...]) -> None:
        self.candidates = candidates
        self.steps: dict[int, int] = dict.fromkeys(candidates, 0)
        self._start_probing()

    def _start_probing(self) -> None:
        self._queue = list(self.candidates)
        self._cost: dict[int, float] | None = {}
        self._next(self._queue.pop(0), self.BLOCK)

    def _next(self, threads: int, steps: int) -> None:
        self.current, self._left, self._t0 = threads, steps, time.perf_counter()

    def tick(self) -> int:
        """Count one step; return the thread count for the next one."""
        self.steps[self.current] += 1
        self._left -= 1
        if self._left > 0 or len(self.candidates) == 1:
            return self.current
        if self._cost is not None:  # a probe block ended
            self._cost[self.current] = time.perf_counter() - self._t0
            if self._queue:
                self._next(self._queue.pop(0), self.BLOCK)
            else:
                best = min(self._cost, key=self._cost.__getitem__)
                self._cost = None
                self._next(best, self.BLOCK * self.EXPLOIT)
        else:  # the exploitation ended: time the candidates again
            self._start_probing()
        return self.current

    def most_used(self) -> int:
        return max(self.steps, key=self.steps.__getitem__)


class _References:
    """The references at t₀ … t_n in order (iterate once), as :class:`Reference` of joint
    coordinates, ``(nv,)`` rows when the runs share one trajectory, ``(N_active, nv)``
    otherwise; evaluated in chunks of steps (bounded memory for per-run trajectories);
    ``keep(mask)`` drops runs from the references still to come."""

    def __init__(self, trajs: list[Trajectory], h: float, n_steps: int, n_runs: int, nv: int) -> None:
        self.trajs, self.h, self.n_steps = trajs, h, n_steps
        self.shared = len(trajs) == 1
        self.active = np.arange(len(trajs))
        self.chunk = 1000 if self.shared else max(8, min(1000, 2_000_000 // max(1, n_runs * nv)))
        self.base = -1
        self.rows: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def _load(self, k0: int) -> None:
        k1 = min(k0 + self.chunk, self.n_steps + 1)
        ts = np.arange(k0, k1) * self.h
        if self.shared:
            self.rows = self.trajs[0].evaluate_many(ts)
        else:
            parts = [self.trajs[i].evaluate_many(ts) for i in self.active]
            self.rows = tuple(np.stack([p[j] for p in parts], axis=1) for j in range(3))  # type: ignore[assignment]
        self.base = k0

    def __iter__(self):
        for k in range(self.n_steps + 1):
            if self.rows is None or not (self.base <= k < self.base + self.chunk):
                self._load(k)
            kk = k - self.base
            th, v, a = self.rows  # type: ignore[misc]
            yield Reference(th[kk], v[kk], a[kk])

    def keep(self, mask: np.ndarray) -> None:
        if not self.shared:
            self.active = self.active[mask]
            self.rows = tuple(r[:, mask] for r in self.rows)  # type: ignore[assignment,union-attr]


class Lockstep:
    """State and buffers of the N runs; ``run`` advances all of them to the end through the sampled loop."""

    def __init__(self, robot, trajs, states, h, n_steps, every, bound) -> None:
        self.robot, self.trajs = robot, trajs
        self.velocity_bound = bound
        self.h, self.n_steps, self.every = h, n_steps, every
        n, nv = len(states), robot.nv
        self.n = n
        self.theta0 = np.array(
            [start_coordinates(robot, trajs[i if len(trajs) > 1 else 0], s.q) for i, s in enumerate(states)]
        )
        self.v0 = np.array([s.v for s in states])
        self.n_rec = n_steps // every + 1
        self.rec = {k: np.full((n, self.n_rec, nv), np.nan) for k in ("q", "v", "q_hat", "v_hat", "tau")}
        self.n_samples = np.zeros(n, dtype=int)
        self.diverged_at = np.full(n, np.nan)
        self.diverged_joint: list[str | None] = [None] * n
        self.active = np.arange(n)
        self.shared = len(trajs) == 1

    def run(self, period: Period, threads: ThreadChooser, report) -> None:
        rec_q, rec_v, rec_qh, rec_vh, rec_tau = (self.rec[k] for k in ("q", "v", "q_hat", "v_hat", "tau"))
        B = self.velocity_bound
        X = 1e3 * max(1.0, B)
        theta0 = [self.theta0]  # the active runs' initial θ, filtered with them
        all_active = [True]

        def set_threads(n: int) -> None:
            period.controller.use_threads(n, max(threads.candidates))
            period.plant.use_threads(n, max(threads.candidates))

        set_threads(threads.current)

        def record(row, t, theta, v, obs, v_hat, tau) -> None:
            idx = slice(None) if all_active[0] else self.active
            rec_q[idx, row] = theta
            rec_v[idx, row] = v
            rec_qh[idx, row] = theta - obs.position_error(theta)
            rec_vh[idx, row] = v_hat
            rec_tau[idx, row] = tau
            self.n_samples[self.active] = row + 1

        def monitor(t, theta, v, dx, obs):
            before = threads.current  # the thread count for the next period
            if threads.tick() != before:
                set_threads(threads.current)
            x = theta - theta0[0]
            # one test for the whole batch (NaN fails every comparison); per run only if it fails
            if np.abs(v).max() <= B and np.abs(x).max() <= X and obs.finite().all():
                return None
            ok_v = (np.abs(v) <= B).all(axis=1)
            ok_x = (np.abs(x) <= X).all(axis=1)
            ok = ok_v & ok_x & obs.finite()
            if ok.all():
                return None
            self._freeze(~ok, ok_v, ok_x, x, v, t)
            self.active = self.active[ok]
            theta0[0] = theta0[0][ok]
            all_active[0] = False
            return ok

        refs = _References(self.trajs, self.h, self.n_steps, self.n, self.robot.nv)
        core.run(
            period, refs, self.theta0.copy(), self.v0.copy(), self.h, self.n_steps, self.every, record, monitor,
            report=report,
        )  # fmt: skip

    def run_compiled(self, plan, states, candidates: tuple[int, ...]) -> tuple[dict, dict[int, int]]:
        """All runs by the compiled sample period (:mod:`armtrack.simulation.native`); returns
        the sensor/actuator reports (counted per run and sample) and the runs per thread count.

        With several thread counts to choose from, a few runs are first timed with each and the
        rest run with the fastest (on a machine whose cores are busy with other work a second
        thread can cost more than it gains); the numbers do not depend on it."""
        refs = self._compiled_references()
        q0, q_hat0 = np.array([s.q for s in states]), np.array([s.q_hat for s in states])

        def group(i0: int, i1: int, threads: int):
            sel = slice(i0, i1)
            r = refs if self.shared else tuple(x[sel] for x in refs)
            out = {k: v[sel] for k, v in self.rec.items()}
            t0 = time.perf_counter()
            res = native.run(
                plan, self.robot, r, q0[sel], self.v0[sel], q_hat0[sel], self.theta0[sel], self.n_steps, threads,
                out=out, runs=sel,
            )  # fmt: skip
            return res, (time.perf_counter() - t0) / max(i1 - i0, 1)

        probe = 4 * max(candidates)
        parts, used, i0 = [], dict.fromkeys(candidates, 0), 0
        best = max(candidates)
        if len(candidates) > 1 and self.n >= 4 * probe * len(candidates):
            cost = {}
            for threads in candidates:
                res, cost[threads] = group(i0, i0 + probe, threads)
                parts.append(res)
                used[threads] += probe
                i0 += probe
            best = min(cost, key=cost.__getitem__)
        parts.append(group(i0, self.n, best)[0])
        used[best] += self.n - i0
        c = {k: [x for p in parts for x in p.counters[k]] for k in parts[0].counters}
        self._compiled_divergence(c, parts)
        return _compiled_reports(plan, self.robot, c), used

    def _compiled_references(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q_d, q̇_d, q̈_d) on the whole grid as configurations: ``(T, nq)``… shared, or
        ``(N, T, nq)``… one per run."""
        chart = JointChart(self.robot)
        ts = np.arange(self.n_steps + 1) * self.h

        def refs_of(tr: Trajectory):
            th, v, a = tr.evaluate_many(ts)
            return chart.configuration(np.asarray(th, dtype=float)), v, a

        if self.shared:
            return refs_of(self.trajs[0])
        per_run = [refs_of(tr) for tr in self.trajs]
        return tuple(np.array([p[j] for p in per_run]) for j in range(3))  # type: ignore[return-value]

    def _compiled_divergence(self, c: dict, parts: list) -> None:
        """Samples per run, and the time and first joint of each compiled run that diverged."""
        v_end = np.concatenate([p.v_end for p in parts])
        x_end = np.concatenate([p.x_end for p in parts])
        self.n_samples[:] = c["rows"]
        B = self.velocity_bound
        X = 1e3 * max(1.0, B)
        names = self.robot.joint_names
        for i, k in enumerate(c["diverged_step"]):
            if k < 0:
                continue
            self.diverged_at[i] = (k + 1) * self.h
            bad_v = ~(np.abs(v_end[i]) <= B)
            bad_x = ~(np.abs(x_end[i]) <= X)
            j = np.flatnonzero(bad_v if bad_v.any() else bad_x)
            self.diverged_joint[i] = names[int(j[0])] if j.size else None

    def _freeze(self, bad, ok_v, ok_x, x, v, t: float) -> None:
        names = self.robot.joint_names
        B = self.velocity_bound
        X = 1e3 * max(1.0, B)
        for j in np.flatnonzero(bad):
            run = int(self.active[j])
            self.diverged_at[run] = t
            if not ok_v[j]:
                joint = int(np.flatnonzero(~(np.abs(v[j]) <= B))[0])
            elif not ok_x[j]:
                joint = int(np.flatnonzero(~(np.abs(x[j]) <= X))[0])
            else:
                joint = None
            self.diverged_joint[run] = None if joint is None else names[joint]

    def result(self, robot: Robot, info: dict, run_info: tuple, wall: float) -> BatchResult:
        t = (np.arange(self.n_rec) * self.every) * self.h
        if self.shared:
            refs = self.trajs[0].evaluate_many(t)
            q_ref, v_ref, a_ref = (np.broadcast_to(r, (self.n, *r.shape)) for r in refs)
        else:
            per_run = [tr.evaluate_many(t) for tr in self.trajs]
            q_ref, v_ref, a_ref = (np.array([p[j] for p in per_run]) for j in range(3))
        diverged = ~np.isnan(self.diverged_at)
        return BatchResult(
            t=t,
            **self.rec,
            q_ref=q_ref,
            v_ref=v_ref,
            a_ref=a_ref,
            diverged=diverged,
            diverged_at=self.diverged_at,
            diverged_joint=tuple(self.diverged_joint),
            n_samples=self.n_samples,
            joint_names=robot.joint_names,
            continuous_joints=tuple(j.kind == "continuous" for j in robot.joints),
            joint_kinds=tuple(j.kind for j in robot.joints),
            info=info,
            run_info=run_info,
            wall_time=wall,
        )


def _compiled_reports(plan, robot: Robot, c: dict) -> dict:
    """The sensor/actuator reports of a compiled batch, summed over runs (fractions of run-samples)."""
    out: dict = {}
    n = len(c["samples"])
    total = {
        k: int(np.sum(c[k])) for k in ("samples", "saturated_samples", "saturated_entries", "rate_limited_samples")
    }
    if plan.sensor is not None:
        out["sensor"] = {**plan.sensor.describe(), "samples": total["samples"] // max(n, 1)}
    rep = native.actuator_report(plan, robot, {k: [v] for k, v in total.items()}, 0)
    if rep is not None:
        out["actuator"] = {**rep, "samples": total["samples"] // max(n, 1), "counted_over": "run-samples"}
    return out
