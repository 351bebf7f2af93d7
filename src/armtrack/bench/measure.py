"""Measurements behind ``armtrack bench``: how fast armtrack runs its closed loops.

Four sections, each a list of rows (plain dicts, JSON-ready):

* ``controller`` — per-sample cost of observer + controller through armtrack's interfaces
  against the bare Pinocchio calls the torque law needs (paper arm and Panda, both forms);
* ``single_run`` — wall time of a 10 s sampled run (1 kHz, zero-order hold, RK4 plant) with
  :func:`armtrack.simulate` against :func:`~armtrack.bench.setups.bare_loop`, a hand-written loop doing the same
  arithmetic, interleaved in the same process; key ``ratio_vs_bare``. One row per arm with the
  ideal plant and one with damping and Coulomb friction (:data:`~armtrack.bench.setups.FRICTION`; the bare loop then
  subtracts the same friction torque at each RK4 stage), and one per arm on the ideal
  :class:`~armtrack.parts.plants.mujoco.MujocoPlant` (MuJoCo's RK4; the bare loop is the ideal one,
  so ``max_difference`` is the MuJoCo–Pinocchio gap) when MuJoCo is installed. The loop is timed
  without simulate's one-off stability pre-check (which the bare loop does not do); the
  pre-check is timed on its own (``stability_check_s``) and ``ratio_vs_bare_with_check``
  includes it;
* ``batch`` — throughput of :func:`armtrack.simulation.simulate_batch` on the Panda for N runs,
  key ``robot_seconds_per_second`` (simulated seconds summed over runs per wall second);
* ``scaling`` — controller cost on n-link planar chains, matrix form against RNEA form;
* ``sweep`` — a study file of 1000 Panda runs of 5 s through ``armtrack sweep``'s executors
  (local, Dask on 1 and 2 workers): wall time, robot-s/s and scaling efficiency (see
  :mod:`armtrack.study.benchmark`).

Every timing is repeated; a row gives the median with ``_min`` and ``_max`` beside it.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from armtrack.bench.setups import FRICTION, Log, Setup, bare_loop, panda_setup, paper_setup, random_states
from armtrack.bench.timing import cores, machine, stats, timed
from armtrack.gains import GainSet
from armtrack.models import planar_arm
from armtrack.parts.plants import PinocchioPlant, Plant
from armtrack.robot import Robot
from armtrack.simulation import native, simulate
from armtrack.simulation.batch import simulate_batch
from armtrack.study.benchmark import sweep_section
from armtrack.trajectories import paper_case


def controller_cost(setup: Setup, *, samples: int, repeats: int) -> list[dict[str, Any]]:
    """Per-sample µs of observer + controller (velocity, torque, step) against the Pinocchio
    calls the torque needs: CRBA + Coriolis matrix + gravity (matrix form), two RNEA (RNEA form)."""
    model = setup.robot.model
    data = model.createData()
    states = random_states(setup, samples)
    zero = np.zeros(model.nv)
    h = 1e-3
    rows = []
    for form in ("matrix", "rnea"):
        ctrl, obs = setup.controller(form), setup.observer()

        def interface(ctrl=ctrl, obs=obs) -> None:
            for q, _v, ref, q_hat in states:
                v_hat = obs.velocity(0.0, q, ref, q_hat)
                tau = ctrl.torque(0.0, q, v_hat, ref)
                obs.step(0.0, q, ref, q_hat, tau, h, ref)

        def raw(form=form) -> None:
            if form == "matrix":
                for q, v_hat, _ref, _qh in states:
                    pin.crba(model, data, q)
                    pin.computeCoriolisMatrix(model, data, q, v_hat)
                    pin.computeGeneralizedGravity(model, data, q)
            else:
                for q, v_hat, ref, _qh in states:
                    pin.rnea(model, data, q, v_hat, ref.a)
                    pin.rnea(model, data, q, v_hat, zero)

        interface()  # warm-up
        raw()
        t_if, t_raw, ratios = [], [], []
        for _ in range(repeats):  # interleaved
            a = timed(interface)[0] / samples * 1e6
            b = timed(raw)[0] / samples * 1e6
            t_if.append(a)
            t_raw.append(b)
            ratios.append(a / b)
        rows.append(
            {
                "robot": setup.name,
                "nv": setup.robot.nv,
                "form": form,
                **stats(t_if, "armtrack_us"),
                **stats(t_raw, "pinocchio_us"),
                **stats(ratios, "ratio"),
            }
        )
    return rows


def _interleaved(armtrack_run, bare_run, pre_check, repeats: int) -> tuple[tuple[list, list, list, list], Any, Any]:
    """``repeats`` rounds of the armtrack run and the bare loop, alternating which goes first, then
    the pre-check and the armtrack run on the Python sample period: their wall times (s), and the
    last results of the armtrack run and of the bare loop."""
    t_a, t_b, t_c, t_p = [], [], [], []
    for i in range(repeats):  # interleaved, alternating which goes first
        if i % 2:
            dt_a, res = timed(armtrack_run)
            dt_b, ref = timed(bare_run)
        else:
            dt_b, ref = timed(bare_run)
            dt_a, res = timed(armtrack_run)
        dt_c = timed(pre_check)[0]
        with native.disabled():  # the same run on the Python sample period, for comparison
            dt_p = timed(armtrack_run)[0]
        t_a.append(dt_a)
        t_b.append(dt_b)
        t_c.append(dt_c)
        t_p.append(dt_p)
    return (t_a, t_b, t_c, t_p), res, ref


def single_run(
    setup: Setup, *, t_final: float, repeats: int, friction: bool = False, mujoco: bool = False
) -> dict[str, Any]:
    """Wall time of ``simulate(..., mode="sampled")`` against :func:`bare_loop`, interleaved.

    The timed ``simulate`` call builds its controller, observer and plant and runs with
    ``check_stability=False``; the pre-check it runs by default
    (:func:`armtrack.analysis.warn_if_unstable`, once per call) is timed separately. With
    ``friction``, the plant is ``PinocchioPlant(robot, **FRICTION)`` and the bare loop
    subtracts the same friction torque. With ``mujoco``, the plant is the ideal
    ``MujocoPlant(robot)`` (damping and friction 0) against the ideal bare loop.
    """
    from armtrack.analysis import warn_if_unstable

    robot, traj = setup.robot, setup.trajectory
    L1, K1, Ld = setup.diagonal_gains()
    q0 = robot.to_configuration(setup.q0)
    effects = FRICTION if friction else None

    def armtrack_run(t: float = t_final):
        ctrl, obs = setup.controller(), setup.observer()
        plant: Plant | None = PinocchioPlant(robot, **FRICTION) if friction else None
        if mujoco:
            from armtrack.parts.plants.mujoco import MujocoPlant

            plant = MujocoPlant(robot, damping=0.0, friction=0.0)
        return simulate(
            robot, traj, ctrl, obs, mode="sampled", t_final=t, q0=setup.q0, check_stability=False, plant=plant
        )

    def bare_run(t: float = t_final):
        return bare_loop(robot.model, traj, L1, K1, Ld, q0, t, friction=effects)

    def pre_check():
        return warn_if_unstable(robot, setup.controller(), setup.observer(), traj, 1000.0, t_final=t_final)

    armtrack_run(0.1), bare_run(0.1), pre_check()  # warm-up
    (t_a, t_b, t_c, t_p), res, ref = _interleaved(armtrack_run, bare_run, pre_check, repeats)
    ratios = [a / b for a, b in zip(t_a, t_b, strict=True)]
    ratios_c = [(a + c) / b for a, b, c in zip(t_a, t_b, t_c, strict=True)]
    ratios_p = [p / b for p, b in zip(t_p, t_b, strict=True)]
    diff = max(float(np.max(np.abs(getattr(res, k) - ref[k]))) for k in ("q", "v", "v_hat", "tau"))
    return {
        "robot": setup.name,
        "plant": "mujoco (RK4)" if mujoco else "damping+friction" if friction else "ideal",
        "nv": robot.nv,
        "t_final": t_final,
        "rate": 1000.0,
        **stats(t_a, "armtrack_s"),
        **stats(t_b, "bare_s"),
        **stats(ratios, "ratio_vs_bare"),
        **stats(t_c, "stability_check_s"),
        **stats(ratios_c, "ratio_vs_bare_with_check"),
        "implementation": res.info["sample_period"]["implementation"],
        **stats(t_p, "python_s"),
        **stats(ratios_p, "python_ratio_vs_bare"),
        "max_difference": diff,
    }


def batch_throughput(
    setup: Setup, sizes: tuple[tuple[int, float], ...], *, repeats: int, log: Log
) -> list[dict[str, Any]]:
    """Robot-seconds per second of :func:`simulate_batch` for each (N, t_final)."""
    robot = setup.robot
    rng = np.random.default_rng(0)
    gains = GainSet(setup.Lambda1, setup.K1, setup.L_d)
    rows = []
    for n, t_final in sizes:
        q0s = setup.q0 + rng.uniform(-0.05, 0.05, (n, robot.nv))
        rates, walls, diverged = [], [], 0
        for _ in range(repeats):
            res = simulate_batch(robot, setup.trajectory, q0s=q0s, gains=gains, t_final=t_final, output_dt=t_final)
            rates.append(res.robot_seconds_per_second)
            walls.append(res.wall_time)
            diverged = int(res.diverged.sum())
        rows.append(
            {
                "robot": setup.name,
                "n_runs": n,
                "t_final": t_final,
                "num_threads": res.info["num_threads"],
                "implementation": res.info["sample_period"]["implementation"],
                **stats(rates, "robot_seconds_per_second"),
                **stats(walls, "wall_s"),
                "diverged": diverged,
            }
        )
        log(f"  N = {n:4d}: {rows[-1]['robot_seconds_per_second']:8.1f} robot-s/s")
    return rows


def scaling(ns: tuple[int, ...], *, samples: int, repeats: int, log: Log) -> list[dict[str, Any]]:
    """Controller torque µs per call on n-link planar chains, matrix form against RNEA form."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in ns:
            path = Path(tmp) / f"planar_{n}.urdf"
            planar_arm(n, path=path)
            robot = Robot.from_urdf(path)
            setup = Setup(f"planar {n}", robot, paper_case(2, n), 2.0, 30.0, 30.0, np.zeros(n))
            states = random_states(setup, samples)
            forms = {form: setup.controller(form) for form in ("matrix", "rnea")}
            times: dict[str, list[float]] = {form: [] for form in forms}
            for ctrl in forms.values():  # warm-up
                ctrl.torque(0.0, *states[0][:3])
            for _ in range(repeats):
                for form, ctrl in forms.items():
                    t0 = time.perf_counter()
                    for q, v, ref, _qh in states:
                        ctrl.torque(0.0, q, v, ref)
                    times[form].append((time.perf_counter() - t0) / samples * 1e6)
            speed = [m / r for m, r in zip(times["matrix"], times["rnea"], strict=True)]
            rows.append(
                {
                    "n": n,
                    **stats(times["matrix"], "matrix_us"),
                    **stats(times["rnea"], "rnea_us"),
                    **stats(speed, "speedup"),
                }
            )
            log(f"  n = {n:2d}: matrix {rows[-1]['matrix_us']:7.1f} µs, rnea {rows[-1]['rnea_us']:7.1f} µs")
    return rows


# ---------------------------------------------------------------------- everything
def online_latency(setup: Setup, *, t_final: float, repeats: int, paced_s: float = 2.0) -> dict[str, Any]:
    """Step latency of :class:`armtrack.online.Tracker` (observer + controller, one sample, and
    its record) when armtrack's own plant drives it at 1 kHz (µs; only the step is timed):

    * ``p50_us``, ``p99_us``, ``max_us`` — steps back to back, ``repeats`` runs of ``t_final`` s;
    * ``paced_p50_us``, ``paced_p99_us``, ``paced_max_us`` — one step per millisecond of wall
      clock for ``paced_s`` s, as a robot's control loop calls it: between steps the caches
      cool down, so this is the figure a driver sees (several times the back-to-back one on a
      shared machine)."""
    from armtrack.online import Tracker
    from armtrack.parts.plants import PinocchioPlant

    robot, h = setup.robot, 1e-3

    def run(duration: float, paced: bool) -> np.ndarray:
        tracker = Tracker(robot, setup.trajectory, setup.controller(), setup.observer(), 1.0 / h, duration=duration)
        plant = PinocchioPlant.ideal(robot).start(h)
        q, v = robot.to_configuration(setup.q0), np.zeros(robot.nv)
        tracker.start(0.0, q)
        start = time.perf_counter()
        for k in range(round(duration / h) + 1):
            if paced:
                time.sleep(max(0.0, start + k * h - time.perf_counter()))
            tau = tracker.step(k * h, q)
            q, v, _ = plant.step(k * h, q, v, tau)
        return tracker.latency * 1e6

    us = np.concatenate([run(t_final, False) for _ in range(repeats)])
    paced = run(paced_s, True)
    (p50, p99), (q50, q99) = np.percentile(us, [50, 99]), np.percentile(paced, [50, 99])
    return {"robot": setup.name, "steps": int(us.size), "p50_us": float(p50), "p99_us": float(p99),
            "max_us": float(us.max()), "paced_steps": int(paced.size), "paced_p50_us": float(q50),
            "paced_p99_us": float(q99), "paced_max_us": float(paced.max()), "goal_p99_us": 100.0}  # fmt: skip


def _has_mujoco() -> bool:
    import importlib.util

    return importlib.util.find_spec("mujoco") is not None


def run_all(*, quick: bool = False, log: Log | None = None) -> dict[str, Any]:
    """All four sections; ``quick`` shortens every measurement (for a smoke test, < 1 min)."""
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    t0 = time.perf_counter()
    if quick:
        reps, samples, t_single = 2, 200, 1.0
        sizes = ((1, 0.2), (10, 0.2), (100, 0.1), (1000, 0.02))
        ns = (2, 4, 8, 16, 32, 64)
    else:
        reps, samples, t_single = 7, 2000, 10.0
        sizes = ((1, 10.0), (10, 10.0), (100, 2.0), (1000, 1.0))
        ns = (2, 4, 8, 16, 32, 64)
    log("armtrack bench" + (" --quick" if quick else "") + f" on {machine()['cpu']} ({cores()} cores)")
    setups = [paper_setup(), panda_setup()]
    out: dict[str, Any] = {"machine": machine(), "quick": quick}
    log("[1/4] controller + observer per sample vs raw Pinocchio calls")
    out["controller"] = [row for s in setups for row in controller_cost(s, samples=samples, repeats=reps)]
    log(f"[2/4] single {t_single:g} s sampled run (1 kHz): armtrack vs bare loop, {reps} interleaved repeats")
    out["single_run"] = []
    plants = [{"friction": False}, {"friction": True}] + ([{"mujoco": True}] if _has_mujoco() else [])
    for kind in plants:
        for s in setups:
            out["single_run"].append(single_run(s, t_final=t_single, repeats=reps, **kind))
            row = out["single_run"][-1]
            log(f"  {s.name} ({row['plant']}): ratio_vs_bare = {row['ratio_vs_bare']:.3f}")
    log(f"[3/4] batch throughput, panda, N = {', '.join(str(n) for n, _ in sizes)}")
    out["batch"] = batch_throughput(setups[1], sizes, repeats=max(1, reps // 2), log=log)
    panda_single = out["single_run"][1]
    single_rate = panda_single["t_final"] / panda_single["armtrack_s"]  # one simulate() loop
    for row in out["batch"]:
        row["simulate_robot_seconds_per_second"] = single_rate
        row["vs_simulate"] = row["robot_seconds_per_second"] / single_rate
    log(f"[4/4] scaling on planar chains, n = {', '.join(map(str, ns))}")
    out["scaling"] = scaling(ns, samples=max(50, samples // 4), repeats=reps, log=log)
    compiled_sections(out, setups, t_single=t_single, reps=reps, log=log)
    log("[sweep] a study file of Panda runs: local executor, Dask with 1 and 2 workers")
    out["sweep"] = sweep_section(*((40, 0.5, 10) if quick else (1000, 5.0, 125)), log=log)
    log("[+] online Tracker step latency, panda, 1 kHz")
    out["online"] = [online_latency(setups[1], t_final=t_single, repeats=reps, paced_s=0.5 if quick else 3.0)]
    out["total_s"] = time.perf_counter() - t0
    return out


def compiled_sections(out: dict[str, Any], setups: list[Setup], *, t_single: float, reps: int, log: Log) -> None:
    """Continuous mode, MuJoCo and the floor (:mod:`armtrack.bench.compiled`) into ``out``."""
    from armtrack.bench import compiled as bc

    log(f"[+] continuous {t_single:g} s (tolerance {bc.CONTINUOUS_TOL:g}, 1 ms output) vs a plain solve_ivp loop")
    out["continuous"] = [bc.continuous_run(s, t_final=t_single, repeats=reps) for s in setups]
    for r in out["continuous"]:
        log(f"  {r['robot']}: ratio_vs_bare = {r['ratio_vs_bare']:.3f} ({r['rhs']} right-hand side)")
    rows = [bc.mujoco_run(s, t_final=t_single, repeats=reps) for s in setups]
    out["mujoco"] = [r for r in rows if r is not None]
    for r in out["mujoco"]:
        log(f"  mujoco {r['robot']}: ratio_vs_mujoco = {r['ratio_vs_mujoco']:.3f}")
    log(f"[+] the other schemes' compiled parts, {t_single / 5:g} s sampled runs vs the Python sample period")
    out["parts"] = [row for s in setups for row in bc.parts_run(s, t_final=t_single / 5, repeats=max(1, reps // 2))]
    for r in out["parts"]:
        log(f"  {r['robot']} {r['scheme']}: ratio_vs_python = {r['ratio_vs_python']:.3f}")
    log(f"[+] the disturbance observer's sample period vs the paper scheme's, {t_single / 5:g} s sampled runs")
    out["compensation"] = [bc.compensation_run(s, t_final=t_single / 5, repeats=max(1, reps // 2)) for s in setups]
    for r in out["compensation"]:
        log(f"  {r['robot']} ({r['implementation']}): ratio_vs_paper = {r['ratio_vs_paper']:.3f}")
    out["floor"] = bc.floor(setups)
    floor = {r["robot"]: r["floor_us"] for r in out["floor"]}
    for r in out["single_run"] + out["mujoco"]:
        if r["robot"] in floor:  # the floor's share of the measured time per step
            r["floor_fraction"] = floor[r["robot"]] * 1e-6 * r["t_final"] * 1000.0 / r["armtrack_s"]
    for r in out["batch"]:
        if setups[1].name in floor:
            best = r["num_threads"] / (floor[setups[1].name] * 1e-6 * 1000.0)  # robot-s/s at the floor
            r["floor_robot_seconds_per_second"] = best
            r["floor_fraction"] = r["robot_seconds_per_second"] / best
