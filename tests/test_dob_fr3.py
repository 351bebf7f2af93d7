"""The disturbance observer's FR3 experiment (examples/drive_fr3_dob.toml) on a plant it does
not model, offline: the FR3's URDF and flange load (as franky-sim reports them) on MuJoCo with
rotor inertia, joint damping and dry friction (``frictionloss``, which makes joints stick) of
this test's own choosing, the torque applied one sample late and limited to 1 N·m per sample,
as in the drive (docs/drive.md, "The disturbance observer on the nominal URDF").

What it holds: the example tracks at least 10× better than the paper scheme with
drive_fr3.toml's gains and no friction values (the issue's franky-sim goal, here on a plant
whose values are known), and its gains are stable on the nominal rigid model with that sample
of delay too, so the loop does not rely on the unmodelled rotor inertia to be stable. A plain
numpy period map of the loop linearised at q0 (equal to armtrack's sampled-loop check without
the delay) gives the numbers of docs/drive.md: what limits the observer on drive_fr3.toml's
gains, and the example's margins.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from armtrack.drive.model import Load, urdf_with_load
from armtrack.experiment import experiment_from_dict
from armtrack.io.toml import tomllib

pytest.importorskip("mujoco")
franky_sim = pytest.importorskip("franky_sim")
from franky_sim.base_simulator import RobotParameters  # noqa: E402
from franky_sim.urdf import FR3_URDF  # noqa: E402

pytestmark = pytest.mark.slow

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

#: the plant's terms that the URDF lacks, per joint (1–4, 5–7): this test's values, of the order
#: of a 7-joint arm's geared joints (not franky-sim's)
ARMATURE = [0.2, 0.2, 0.2, 0.2, 0.08, 0.08, 0.08]  # kg·m², rotor inertia at the joint
DAMPING = 0.2  # N·m·s/rad
FRICTION = [1.0, 1.0, 1.0, 1.0, 0.7, 0.4, 0.25]  # N·m, MuJoCo frictionloss
#: how the drive applies the torque: one sample late, at most 1 N·m of change per 1 ms sample
ACTUATOR = {"delay": 1, "rate_limit": 1000.0, "limits": "urdf"}


@pytest.fixture(scope="module")
def fr3_urdf(tmp_path_factory) -> Path:
    """The FR3's URDF with the flange load franky-sim reports, as `armtrack drive` writes it."""
    p = RobotParameters()
    load = Load(p.ee_mass, np.array(p.ee_com), np.array(p.ee_inertia).reshape(3, 3))
    path = tmp_path_factory.mktemp("fr3") / "robot.urdf"
    path.write_text(urdf_with_load(FR3_URDF, load))
    return path


def _run(example: str, urdf: Path, plant: dict) -> tuple[float, np.ndarray]:
    """RMS ‖q − q_d‖ over t ≥ 5 s (rad) and the per-joint RMS ``(7,)`` of an example run
    offline on ``plant`` with the drive's actuator (the [drive] table is not a run's)."""
    data = tomllib.loads((EXAMPLES / example).read_text())
    data.pop("drive")
    data.pop("output")
    data.update(robot={"urdf": str(urdf)}, plant=plant, actuator=ACTUATOR)
    result = experiment_from_dict(data, base_dir=urdf.parent).simulate()
    z = result.tracking_error
    window = result.t >= 5.0
    return result.metrics(5.0).rms_tracking_error, np.sqrt(np.mean(z[window] ** 2, axis=0))


MUJOCO = {"type": "mujoco", "integrator": "implicitfast", "damping": DAMPING, "armature": ARMATURE,
          "friction": FRICTION}  # fmt: skip


def test_the_disturbance_observer_example_tracks_ten_times_better_than_the_paper_scheme(fr3_urdf):
    paper, paper_joints = _run("drive_fr3.toml", fr3_urdf, MUJOCO)
    dob, dob_joints = _run("drive_fr3_dob.toml", fr3_urdf, MUJOCO)
    print(
        f"\nRMS ‖q − q_d‖ over t ≥ 5 s: paper {paper:.3e} rad, disturbance observer {dob:.3e} rad "
        f"({paper / dob:.1f}×)\n per joint: {np.round(paper_joints, 4)}\n    and     {np.round(dob_joints, 4)}"
    )
    # on the wrist, eq. (14)'s stiffness 1 + K1 Λ1 is about 1.1 N·m/rad with drive_fr3.toml's
    # K1 = 10 M_77: 0.25 N·m of dry friction holds joint 7 up to 0.2 rad from where it is told
    assert paper > 0.05
    assert dob <= 0.1 * paper
    assert np.all(dob_joints <= 0.25 * paper_joints)  # on every joint, not by one alone


def test_the_examples_gains_are_stable_on_the_nominal_model_with_a_sample_of_delay(fr3_urdf):
    """On the rigid URDF (no rotor inertia, damping or friction) with the torque one sample
    late, the example's loop still tracks: its wrist and joints 1/3 gains were chosen against
    this model as well as against the heavier arm (docs/drive.md)."""
    rms, _ = _run("drive_fr3_dob.toml", fr3_urdf, {"type": "ideal"})
    assert rms < 1e-3


# ---------------------------------------------------------------------------------------------
# The loop linearised at the start posture q0, in plain numpy (independent of armtrack's loop):
# the arm M q̈ + B q̇ = τ held over each period h (M = M̂(q0) + diag(armature); gravity, which
# eq. (14) cancels, and the Coriolis terms, zero at rest, drop out), the torque applied `delay`
# samples late; eq. (14) on M̂(q0) about q_d = const, the observer (15) by forward Euler, and the
# disturbance observer's two sampled stages with u_k = M̂ (q̂̇_k − q̂̇_{k−1}) / h − τ_{k−1}.

H = 1e-3  # s


def _period_map(Mhat, K1, L_d, Lambda1, bandwidth, *, armature=0.0, damping=0.0, delay=1, h=H, stages=2) -> np.ndarray:
    """The one-period map ``(8 nv, 8 nv)`` of the state (q, q̇, q̂, q̂̇_{k−1}, τ_{k−1}, r₁, r₂, τ
    in flight) at period h (s); ``bandwidth`` None: eq. (14) alone; ``stages`` 1: the torque
    subtracts r₁ (the single filter of derivations.md's heavier-joint condition)."""
    from scipy.linalg import expm

    n = len(Mhat)
    M = Mhat + np.diag(np.broadcast_to(armature, (n,)))
    B = damping * np.eye(n)
    X = np.zeros((3 * n, 3 * n))
    X[:n, n : 2 * n] = np.eye(n)
    X[n : 2 * n, n : 2 * n] = -np.linalg.solve(M, B)
    X[n : 2 * n, 2 * n :] = np.linalg.inv(M)
    E = expm(X * h)
    Ad, Bd = E[: 2 * n, : 2 * n], E[: 2 * n, 2 * n :]
    wh = 0.0 if bandwidth is None else bandwidth * h
    keep = 0.0 if bandwidth is None else 1.0  # without the observer its stages are held at zero

    def step(s):
        q, v, q_hat, v_prev, tau_prev, r1, r2, flight = np.split(s, 8)
        v_hat = L_d * (q - q_hat)
        tau = -q - K1 @ (v_hat + Lambda1 * q)  # eq. (14) about q_d = const, Ĉ = 0 at rest
        r1 = keep * (r1 + wh * (Mhat @ (v_hat - v_prev) / h - tau_prev - r1))
        r2 = keep * (r2 + wh * (r1 - r2)) if stages == 2 else 0.0 * r2
        tau = tau - (r2 if stages == 2 else r1)
        x = Ad @ np.concatenate([q, v]) + Bd @ (flight if delay else tau)
        return np.concatenate([x[:n], x[n:], q_hat + h * v_hat, v_hat, tau, r1, r2, tau])

    return np.stack([step(e) for e in np.eye(8 * n)], axis=1)


def _rho_and_mode(A: np.ndarray, n: int) -> tuple[float, np.ndarray]:
    """The spectral radius and |q| of its mode ``(nv,)``, normalised to its largest entry."""
    ev, V = np.linalg.eig(A)
    i = int(np.argmax(np.abs(ev)))
    q = np.abs(V[:n, i])
    return float(np.abs(ev[i])), q / q.max()


def _gains(fr3_urdf):
    from armtrack import Robot

    robot = Robot.from_urdf(fr3_urdf)
    q0 = np.array([0.0, 0.0, 0.0, -1.57, 0.0, 1.57, 0.785])
    Mhat = robot.mass_matrix(q0)
    dob = tomllib.loads((EXAMPLES / "drive_fr3_dob.toml").read_text())
    return robot, q0, Mhat, np.diag(10.0 * np.diag(Mhat)), np.array(dob["controller"]["K1"], dtype=float)


def test_the_linearised_loop_is_armtracks_sampled_check_and_shows_what_limits_each_file(fr3_urdf):
    from armtrack.parts.controllers import BacksteppingController
    from armtrack.parts.observers import LinearVelocityObserver
    from armtrack.simulation.stability import check_loop
    from armtrack.trajectories import Sinusoid

    robot, q0, Mhat, K_paper, K_dob = _gains(fr3_urdf)
    n = robot.nv
    # without delay and compensation, the map's ρ is armtrack's sampled-loop check on the model
    # (linearised about a moving reference; the slow mode of eq. (14) alone sets ρ here)
    ref = Sinusoid(offset=q0, amplitude=0.1, frequency=0.2, phase=-np.pi / 2)
    check = check_loop(robot, BacksteppingController(robot, 5.0, K_paper), LinearVelocityObserver(robot, 30.0), ref,
                       1000.0, t_final=10.0, find_h_max=False)  # fmt: skip
    rho0, _ = _rho_and_mode(_period_map(Mhat, K_paper, 30.0, 5.0, None, delay=0), n)
    assert rho0 == pytest.approx(check.rho, abs=2e-4) and rho0 < 1.0
    print(f"\nρ: drive_fr3.toml's gains, no delay {rho0:.5f} (armtrack's check {check.rho:.5f})", end="")
    # drive_fr3.toml's gains with the torque one sample late: unstable on the rigid model, in the
    # mode of joints 1 and 3 (aligned at q0, q2 = 0: M̂'s second-smallest eigenvalue, 0.016 kg·m²)
    rho, mode = _rho_and_mode(_period_map(Mhat, K_paper, 30.0, 5.0, None), n)
    print(f", one sample late {rho:.5f}", end="")
    assert rho > 1.005 and mode[[0, 2]].min() > 0.9 and np.delete(mode, [0, 2]).max() < 0.1
    # ... and with its disturbance observer at ω_d = 10 and 21 1/s on the heavier arm: unstable,
    # in a mode of the wrist alone
    for bandwidth in (10.0, 21.0):
        heavy = _period_map(Mhat, K_paper, 30.0, 5.0, bandwidth, armature=ARMATURE, damping=DAMPING)
        rho, mode = _rho_and_mode(heavy, n)
        print(f", with the observer at {bandwidth:g} 1/s on the heavier arm {rho:.5f}", end="")
        assert rho > 1.0 and mode[6] == 1.0 and mode[:6].max() < 0.1
    print("\ndrive_fr3_dob.toml's, ω_d = 50 1/s: rigid, heavier, heavier undamped", end="")
    # the example's gains, ω_d = 50 1/s, one sample late: stable on the rigid model and on the
    # heavier arm, with or without its damping
    for armature, damping in ((0.0, 0.0), (ARMATURE, DAMPING), (ARMATURE, 0.0)):
        rho, _ = _rho_and_mode(_period_map(Mhat, K_dob, 100.0, 5.0, 50.0, armature=armature, damping=damping), n)
        print(f" {rho:.5f}", end="")
        assert rho < 1.0, (armature, damping, rho)
    # its margins: ω_d = 70 1/s or K1_77 = 1.2 on the rigid model, or twice the rotor inertia,
    # are unstable (the last stable at ω_d = 30 1/s)
    twice, stiffer = [2.0 * a for a in ARMATURE], K_dob.copy()
    stiffer[6, 6] = 1.2
    margins = {
        "rigid, 70 1/s": _period_map(Mhat, K_dob, 100.0, 5.0, 70.0),
        "rigid, K1_77 = 1.2": _period_map(Mhat, stiffer, 100.0, 5.0, 50.0),
        "twice the rotor inertia, 50 1/s": _period_map(Mhat, K_dob, 100.0, 5.0, 50.0, armature=twice, damping=DAMPING),
        "twice the rotor inertia, 30 1/s": _period_map(Mhat, K_dob, 100.0, 5.0, 30.0, armature=twice, damping=DAMPING),
    }
    rhos = {name: _rho_and_mode(A, n)[0] for name, A in margins.items()}
    print("; " + ", ".join(f"{name}: {rho:.5f}" for name, rho in rhos.items()))
    assert list(np.array(list(rhos.values())) > 1.0) == [True, True, True, False]


def test_the_heavier_joint_condition_of_the_derivation_holds_on_the_sampled_joint():
    """derivations.md §5.1, "On an arm heavier than its model": one joint, one filter stage,
    q̂̇ ≈ q̇ (L_d = 2000 1/s at 10 kHz, no delay): the loop is unstable between the roots of
    m̂ k_d ω² − [a k_p − (b + k_d) k_d] ω + (b + k_d) k_p, and stable for every ω_d once
    K1 (K1 + b) ≥ a (1 + K1 Λ1). The FR3's wrist in the model, the test's rotor inertia and damping."""
    m, a, b, lam = 0.0019, ARMATURE[6], DAMPING, 5.0

    def rho(k1, bandwidth):
        A = _period_map(np.array([[m]]), np.array([[k1]]), 2000.0, lam, bandwidth, armature=a, damping=b,
                        delay=0, h=1e-4, stages=1)  # fmt: skip
        return _rho_and_mode(A, 1)[0]

    k1 = 10.0 * m  # drive_fr3.toml's K1_77: the condition fails, the lower root is near 2.9 1/s
    kp, kd = 1.0 + k1 * lam, k1
    low = min(np.roots([m * kd, -(a * kp - (b + kd) * kd), (b + kd) * kp]).real)
    assert k1 * (k1 + b) < a * kp and low == pytest.approx(2.88, abs=0.01)
    assert rho(k1, 0.8 * low) < 1.0 < rho(k1, 1.25 * low)
    k1 = 1.0  # drive_fr3_dob.toml's: the condition holds, stable at every bandwidth tried
    assert k1 * (k1 + b) >= a * (1.0 + k1 * lam)
    assert all(rho(k1, w) < 1.0 for w in (3.0, 30.0, 300.0, 3000.0))
