"""Figure: collision detection from joint positions on the Panda, by the momentum residual on the
observer's velocity estimate (parts/controllers/disturbance_observer.py) and its whitened
statistic rᵀ Σ⁻¹ r (parts/controllers/detection.py).

Run from the repository root:  python docs/figures/collision_panda.py
Writes docs/figures/collision_panda.png and prints the measurements quoted in docs/compare.md.

Setup: the compare Panda's gains (Λ1 = 2, K1 = 30 diag M(q0)), the linear observer at
L_d = 100 rad/s, the residual at ω_d = 100 1/s without compensation (detection only), 14-bit
encoders, 1 kHz, the rigid-body plant. Σ and the threshold (twice the largest rᵀ Σ⁻¹ r) from
60 s of normal tracking on the compare Panda's tuning reference (0.15 rad, 0.4 Hz); then 60 s of
normal tracking on its evaluation reference (0.2 rad, 0.25 Hz), and a 10 N·m, 50 ms pulse on
joint 4 and on joint 6 at t = 30 s.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from armtrack import simulate
from armtrack.compare.robots import CASES
from armtrack.parts.controllers.disturbance_observer import DisturbanceObserverController, noise_covariance
from armtrack.parts.observers import LinearVelocityObserver
from armtrack.parts.plants import PinocchioPlant
from armtrack.parts.sensors.encoder import Encoder

L_D, OMEGA_D = 100.0, 100.0
T_PULSE, WATCH_FROM = 30.0, 1.0


def run(reference: str, t_final: float, pulse_joint: int | None, **watch):
    case = CASES["panda"]()
    robot = case.robot
    traj, q0, _, _ = case.reference(reference)
    pulses = None if pulse_joint is None else [[T_PULSE, 0.05, pulse_joint, 10.0]]
    ctrl = DisturbanceObserverController(robot, case.Lambda1, case.K1, bandwidth=OMEGA_D, compensate=False, **watch)
    return simulate(
        robot, traj, ctrl, LinearVelocityObserver(robot, L_D), t_final=t_final, mode="sampled",
        q0=robot.to_configuration(q0), plant=PinocchioPlant(robot, damping=0.0, friction=0.0, pulses=pulses),
        sensor=Encoder.bits(14),
    )  # fmt: skip


def statistic(r: np.ndarray, inv: np.ndarray) -> np.ndarray:
    """rᵀ Σ⁻¹ r per sample ``(samples,)``."""
    return np.einsum("ki,ij,kj->k", r, inv, r)


def main() -> None:
    calibration = run("tuning", 60.0, None)
    sigma = noise_covariance(calibration, after=WATCH_FROM)
    inv = np.linalg.inv(sigma)
    r_cal = calibration.extra["tau_d_hat"][calibration.t >= WATCH_FROM]
    threshold = 2.0 * float(statistic(r_cal, inv).max())
    print(f"calibration (tuning reference, 60 s): largest r'S^-1 r {threshold / 2:.1f}, threshold {threshold:.1f}")
    print("  residual's noise, sd per joint (N·m):", np.round(np.sqrt(np.diag(sigma)), 3).tolist())
    watch = dict(noise_covariance=sigma, threshold=threshold, detect_after=WATCH_FROM)
    normal = run("evaluation", 60.0, None, **watch)
    s_normal = statistic(normal.extra["tau_d_hat"][normal.t >= WATCH_FROM], inv)
    print(f"60 s normal tracking: largest r'S^-1 r {s_normal.max():.1f}; false alarm:",
          normal.info["controller"]["collision"]["detected"])  # fmt: skip
    fig, axes = plt.subplots(2, 2, figsize=(10, 6.4), sharex=True)
    for col, joint in enumerate((3, 5)):
        res = run("evaluation", T_PULSE + 0.3, joint, **watch)
        hit = res.info["controller"]["collision"]
        delay = None if hit["time"] is None else 1e3 * (hit["time"] - T_PULSE)
        print(f"pulse on joint {joint + 1}: detected {hit['detected']} on {hit['joint']} after {delay:.0f} ms")
        w = (res.t >= T_PULSE - 0.05) & (res.t <= T_PULSE + 0.15)
        t_ms = 1e3 * (res.t[w] - T_PULSE)
        r = res.extra["tau_d_hat"][w]
        top, bottom = axes[0, col], axes[1, col]
        top.plot(t_ms, r[:, joint], label=f"residual r{joint + 1}")
        top.plot(t_ms, np.where((t_ms >= 0) & (t_ms < 50), 10.0, 0.0), "k:", label="external torque (10 N·m, 50 ms)")
        top.set_ylabel("torque on the pushed joint (N·m)")
        top.set_title(f"Panda, pulse on joint {joint + 1}, 14-bit encoders")
        bottom.semilogy(t_ms, statistic(r, inv), color="C1", label="rᵀ Σ⁻¹ r")
        bottom.axhline(threshold, color="C3", ls="--", label=f"threshold {threshold:.0f} (2 × calibration peak)")
        bottom.set_ylabel("whitened statistic (dimensionless)")
        bottom.set_xlabel("time from the pulse's start (ms)")
        for ax in (top, bottom):
            if delay is not None:
                ax.axvline(delay, color="C2", label=f"detected after {delay:.0f} ms ({hit['joint']})")
            ax.legend(fontsize=7, loc="upper right")
            ax.grid(alpha=0.3)
    fig.tight_layout()
    out = Path(__file__).with_suffix(".png")
    fig.savefig(out, dpi=120)
    print("wrote", out)


if __name__ == "__main__":
    main()
