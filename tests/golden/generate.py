"""The runs whose outputs a restructuring must keep: defined through interfaces that do not move
(experiment tables, ``armtrack.simulate``/``simulate_batch``, ``armtrack.online.Tracker``,
``armtrack.analysis.sampled_loop_check``), on the paper arm, the Panda and the Kinova, on both
implementations of the sample period (compiled and Python).

``tests/test_golden.py`` recomputes every run and compares it with ``golden.npz``, written by
this module from the code as it stood before the restructuring (its commit is in the file's
``meta``): every series to the last bit (its SHA-256) on the platform that wrote the file (same
CPU, numpy and Pinocchio), every 50th sample to round-off elsewhere. Regenerate only when a
change of the numbers is intended and explained::

    python tests/golden/generate.py                  # writes tests/golden/golden.npz
    python tests/golden/generate.py --add CASE ...   # adds (or rewrites) only these cases

A case added after the file was written (a new part) is stored with ``--add``: its entries are
computed by the code that adds it, every other entry stays as it was (``meta["added"]`` records
the commit each added case was computed at).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import platform
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
GOLDEN = HERE / "golden.npz"
SERIES = ("t", "q", "v", "q_hat", "v_hat", "q_ref", "v_ref", "a_ref", "tau")
PANDA_LOCK = ["panda_finger_joint1", "panda_finger_joint2"]


@contextlib.contextmanager
def python_path(on: bool) -> Iterator[None]:
    """Within the block, the compiled sample period is off when ``on`` (the Python path)."""
    old = os.environ.get("ARMTRACK_NO_NATIVE")
    if on:
        os.environ["ARMTRACK_NO_NATIVE"] = "1"
    else:
        os.environ.pop("ARMTRACK_NO_NATIVE", None)
    try:
        yield
    finally:
        if old is None:
            os.environ.pop("ARMTRACK_NO_NATIVE", None)
        else:
            os.environ["ARMTRACK_NO_NATIVE"] = old


def _paper(**tables: dict) -> dict:
    base: dict = {
        "robot": {"example": "paper_arm"},
        "trajectory": {"family": "paper2"},
        "simulation": {"mode": "sampled", "rate": 1000.0, "t_final": 2.0},
    }
    base.update(tables)
    return base


def _panda(**tables: dict) -> dict:
    base: dict = {
        "robot": {"example": "panda", "lock": PANDA_LOCK},
        "trajectory": {"family": "sinusoid", "amplitude": 0.2, "frequency": 0.25},
        "initial_state": {"q0": "offset:0.05"},
        "simulation": {"mode": "sampled", "rate": 1000.0, "t_final": 1.0},
    }
    base.update(tables)
    return base


FRICTION = {"type": "pinocchio", "damping": 0.05, "friction": 0.3, "friction_velocity": 0.05, "armature": 0.02}

#: experiment tables, by case name; every one is run on both implementations where it can
EXPERIMENTS: dict[str, dict] = {
    "paper_case1_continuous": {
        "robot": {"example": "paper_arm"},
        "trajectory": {"family": "paper1"},
        "simulation": {"mode": "continuous", "t_final": 2.0},
    },
    "paper_case2_continuous_friction": {
        "robot": {"example": "paper_arm"},
        "trajectory": {"family": "paper2"},
        "plant": FRICTION,
        "simulation": {"mode": "continuous", "t_final": 1.0},
    },
    "paper_sampled": _paper(),
    "paper_sampled_exact_rule": _paper(observer={"type": "linear", "discretization": "exact"}),
    "paper_realistic": _paper(
        plant=FRICTION,
        sensor={"bits": 14, "noise": 1e-4, "delay": 1, "seed": 3},
        actuator={"limits": [40.0, 20.0], "rate_limit": 2e4, "delay": 1},
        model={"inertia_scale": 1.1},
    ),
    "paper_dirty_derivative": _paper(observer={"type": "dirty_derivative", "bandwidth": 50.0}, plant=FRICTION),
    "paper_model_based": _paper(observer={"type": "model_based"}, sensor={"bits": 16, "seed": 1}),
    "paper_backward_difference": _paper(observer={"type": "backward_difference"}, sensor={"bits": 16}),
    "paper_kalman": _paper(
        observer={"type": "kalman", "accel_density": 1e3, "measurement_variance": 1e-8},
        sensor={"bits": 14, "noise": 1e-4, "seed": 2},
    ),
    "paper_high_gain": _paper(observer={"type": "high_gain"}, actuator={"limits": [60.0, 30.0]}),
    "paper_true_velocity": _paper(observer={"type": "true_velocity"}, plant=FRICTION),
    "paper_computed_torque": _paper(controller={"type": "computed_torque"}),
    "paper_pd_gravity": _paper(controller={"type": "pd_gravity"}),
    "paper_slotine_li": _paper(controller={"type": "slotine_li"}),
    # the compensating controllers (added with their compiled forms; stored from both paths)
    "paper_friction_feedforward": _paper(
        controller={"type": "friction_feedforward", "damping": 0.05, "friction": 0.3, "friction_velocity": 0.05},
        plant=FRICTION,
    ),
    "paper_integral_backstepping": _paper(
        controller={"type": "integral_backstepping", "Lambda_I": 2.0, "limits": [80.0, 20.0]},
        plant=FRICTION,
        actuator={"limits": [80.0, 20.0]},
    ),
    "paper_adaptive_backstepping": _paper(controller={"type": "adaptive_backstepping", "gamma": 2.0}, plant=FRICTION),
    "paper_substeps": _paper(simulation={"mode": "sampled", "rate": 500.0, "t_final": 2.0, "substeps": 2}),
    "paper_mujoco": _paper(plant={"type": "mujoco"}, simulation={"mode": "sampled", "rate": 1000.0, "t_final": 1.0}),
    "panda_sampled": _panda(gains={"Lambda1": 5.0, "K1": "mdiag:30", "L_d": 40.0}),
    "panda_realistic": _panda(
        gains={"Lambda1": 10.0, "K1": "mdiag:100", "L_d": 50.0},
        plant={"type": "pinocchio", "damping": 0.05, "friction": 0.1, "friction_velocity": 0.05, "armature": 0.1},
        sensor={"bits": 14, "delay": 1, "seed": 0},
        actuator={"limits": "urdf"},
        model={"inertia_scale": 1.2},
    ),
    "panda_continuous": _panda(simulation={"mode": "continuous", "t_final": 0.5}),
    "kinova_sampled": {
        "robot": {"example": "kinova"},
        "trajectory": {"family": "sinusoid", "amplitude": 0.2, "frequency": 0.5},
        "gains": {"Lambda1": 2.0, "K1": "mdiag:10", "L_d": 30.0},
        "initial_state": {"q0": "offset:0.05"},
        "simulation": {"mode": "sampled", "rate": 1000.0, "t_final": 1.0},
    },
}


def _arrays(prefix: str, result: object, names: tuple[str, ...] = SERIES) -> dict[str, np.ndarray]:
    return {f"{prefix}/{k}": np.asarray(getattr(result, k), dtype=float) for k in names}


def run_experiment_case(name: str) -> dict[str, np.ndarray]:
    from armtrack.experiment import experiment_from_dict

    tables = json.loads(json.dumps(EXPERIMENTS[name]))
    sim = tables["simulation"]
    substeps = sim.pop("substeps", None)
    exp = experiment_from_dict(tables)
    if substeps is None:
        return _arrays(name, exp.simulate())
    # substeps are not an experiment-file key (yet): the same parts through simulate()
    from armtrack import simulate

    parts, state = exp.parts(), exp.initial_state()
    stages = {k: parts[k] for k in ("plant", "sensor", "actuator") if parts[k] is not None}
    res = simulate(
        exp.robot,
        exp.trajectory,
        parts["controller"],
        parts["observer"],
        **stages,
        t_final=exp.t_final,
        mode="sampled",
        rate=exp.rate,
        q0=state.q,
        v0=state.v,
        q_hat0=state.q_hat,
        substeps=substeps,
    )
    return _arrays(name, res)


def batch_paper() -> dict[str, np.ndarray]:
    from armtrack import GainSet, Robot, paper_case, simulate_batch

    robot = Robot.paper_arm()
    rng = np.random.default_rng(7)
    q0s = rng.uniform(-0.3, 0.3, (6, 2))
    gains = [GainSet(Lambda1=2.0 + i, K1=30.0 + 10 * i, L_d=30.0 + 5 * i) for i in range(6)]
    res = simulate_batch(robot, paper_case(2), q0s=q0s, gains=gains, t_final=2.0, rate=1000.0)
    return _arrays("batch_paper", res, ("t", "q", "v", "q_hat", "v_hat", "tau"))


def batch_panda() -> dict[str, np.ndarray]:
    from armtrack import Robot, simulate_batch
    from armtrack.trajectories import Sinusoid

    robot = Robot.from_example("panda", locked_joints=PANDA_LOCK)
    off = robot.to_coordinates(robot.reference_configuration())
    rng = np.random.default_rng(11)
    q0s = off + rng.uniform(-0.05, 0.05, (4, robot.nv))
    res = simulate_batch(robot, Sinusoid(offset=off, amplitude=0.2, frequency=0.25), q0s=q0s, t_final=1.0)
    return _arrays("batch_panda", res, ("t", "q", "v", "q_hat", "v_hat", "tau"))


def tracker_paper() -> dict[str, np.ndarray]:
    """The online Tracker driven by a PinocchioPlant stepped by hand, 1 kHz, 1 s."""
    from armtrack import Robot, paper_case
    from armtrack.experiment import experiment_from_dict
    from armtrack.online import Tracker

    robot = Robot.paper_arm()
    plant = experiment_from_dict(_paper(plant=FRICTION)).parts()["plant"]
    tracker = Tracker(robot, paper_case(2), rate=1000.0, duration=1.0)
    h = 1e-3
    run = plant.start(h, 1)
    q, v = np.array([0.1, -0.2]), np.zeros(2)
    tracker.start(0.0, q)
    for k in range(1000):
        tau = tracker.step(k * h, q)
        q, v, _ = run.step(k * h, q, v, tau)
    return _arrays("tracker_paper", tracker.result(), ("t", "q", "q_hat", "v_hat", "tau"))


def sampled_check() -> dict[str, np.ndarray]:
    from armtrack import Robot, paper_case
    from armtrack.analysis import sampled_loop_check
    from armtrack.trajectories import Sinusoid

    out = {}
    chk = sampled_loop_check(Robot.paper_arm(), paper_case(2), rate=1000.0, t_lin=[0.0, 1.0, 2.5])
    out["sampled_check/paper_rho"] = np.asarray(chk.rho, dtype=float)
    out["sampled_check/paper_h_max"] = np.asarray([chk.h_max], dtype=float)
    panda = Robot.from_example("panda", locked_joints=PANDA_LOCK)
    off = panda.to_coordinates(panda.reference_configuration())
    chk = sampled_loop_check(
        panda,
        Sinusoid(offset=off, amplitude=0.2, frequency=0.25),
        K1=60.0,
        rate=500.0,
        t_lin=[0.0, 1.0],
        find_h_max=False,
    )
    out["sampled_check/panda_rho"] = np.asarray(chk.rho, dtype=float)
    return out


#: the other cases: name → function returning its arrays
OTHERS: dict[str, Callable[[], dict[str, np.ndarray]]] = {
    "batch_paper": batch_paper,
    "batch_panda": batch_panda,
    "tracker_paper": tracker_paper,
    "sampled_check": sampled_check,
}

#: the cases that have one implementation only (the Python path runs them either way)
PYTHON_ONLY = ("sampled_check",)


def compute(case: str, python: bool) -> dict[str, np.ndarray]:
    with python_path(python):
        arrays = run_experiment_case(case) if case in EXPERIMENTS else OTHERS[case]()
    tag = "py" if python else "native"
    return {f"{tag}/{k}": v for k, v in arrays.items()}


def cases() -> list[tuple[str, bool]]:
    out = []
    for case in [*EXPERIMENTS, *OTHERS]:
        out.append((case, True))
        if case not in PYTHON_ONLY:
            out.append((case, False))
    return out


def platform_key() -> dict[str, str]:
    """What decides whether the floating-point results can be identical to the last bit."""
    import pinocchio

    cpu = ""
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    return {"numpy": np.__version__, "pinocchio": pinocchio.__version__, "machine": platform.machine(), "cpu": cpu}


#: every this many rows (along time) of each series is stored; the whole series as its hash
STRIDE = 50


def digest(arr: np.ndarray) -> str:
    """SHA-256 of the array's float64 values in C order (identical to the last bit or not)."""
    return hashlib.sha256(np.ascontiguousarray(arr, dtype="<f8").tobytes()).hexdigest()


def thin(arr: np.ndarray) -> np.ndarray:
    """Every :data:`STRIDE`-th sample along time (the last axis but one; scalars as they are)."""
    if arr.ndim < 2:
        return arr
    return arr[..., ::STRIDE, :]


def _head() -> str:
    return subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=HERE).stdout.strip()


def _stored_except(only: list[str]) -> tuple[dict[str, np.ndarray], dict[str, str], dict]:
    """The stored entries of every case but ``only``, their hashes and the stored meta; refuses
    another platform (the stored hashes hold on the one that wrote them)."""
    unknown = sorted(set(only) - {c for c, _ in cases()})
    if unknown:
        raise SystemExit(f"unknown case(s) {unknown}; the cases are {sorted({c for c, _ in cases()})}")
    stored = np.load(GOLDEN)
    meta = json.loads(str(stored["__meta__"]))
    if meta["platform"] != platform_key():
        raise SystemExit(f"{GOLDEN} was written on {meta['platform']}, not this platform; regenerate it whole")
    keep = [k for k in stored.files if k != "__meta__" and k.split("/")[1] not in only]
    return {k: stored[k] for k in keep}, {k: meta["sha256"][k] for k in keep}, meta


def main(only: list[str] | None = None) -> None:
    """Write every case into :data:`GOLDEN`; with ``only`` (case names), add or replace just those
    cases' entries and keep every other entry, and the file's commit, as stored."""
    import warnings

    warnings.simplefilter("ignore")
    arrays: dict[str, np.ndarray] = {}
    hashes: dict[str, str] = {}
    meta: dict = {"commit": _head(), "stride": STRIDE, "platform": platform_key()}
    if only:
        arrays, hashes, stored = _stored_except(only)
        meta = {**stored, "added": {**stored.get("added", {}), **dict.fromkeys(only, _head())}}
    for case, python in cases():
        if only and case not in only:
            continue
        print(f"{case} ({'python' if python else 'compiled'})", file=sys.stderr)
        for key, arr in compute(case, python).items():
            arrays[key] = thin(arr)
            hashes[key] = digest(arr)
    meta["sha256"] = hashes
    np.savez_compressed(GOLDEN, __meta__=np.array(json.dumps(meta)), **arrays)
    print(f"wrote {GOLDEN} ({GOLDEN.stat().st_size / 1e3:.0f} kB, {len(arrays)} arrays)", file=sys.stderr)


if __name__ == "__main__":
    args = sys.argv[1:]
    if args and args[0] != "--add":
        raise SystemExit("usage: python tests/golden/generate.py [--add CASE ...]")
    main(args[1:] if args else None)
