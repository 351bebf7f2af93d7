"""Figure: collision detection from joint positions on the Panda, by the momentum residual on the
observer's velocity estimate (parts/controllers/disturbance_observer.py).

Run from the repository root:  python docs/figures/collision_panda.py
Writes docs/figures/collision_panda.png and prints the measurements quoted in the README.

Setup: the compare Panda's evaluation reference (0.2 rad, 0.25 Hz about the SRDF posture), its
gains (Λ1 = 2, K1 = 30 diag M(q0)), the linear observer at L_d = 100 rad/s, the residual at
ω_d = 100 1/s without compensation (detection only), 14-bit encoders, 1 kHz, the rigid-body
plant; thresholds per joint twice the largest |r_j| of 60 s of normal tracking, rounded up.
A 10 N·m, 50 ms pulse on joint 6 (and, for the record, on joint 4) at t = 30 s.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from armtrack import simulate
from armtrack.compare.robots import CASES
from armtrack.parts.controllers.disturbance_observer import DisturbanceObserverController
from armtrack.parts.observers import LinearVelocityObserver
from armtrack.parts.plants import PinocchioPlant
from armtrack.parts.sensors.encoder import Encoder

L_D, OMEGA_D = 100.0, 100.0
THRESHOLD = [9.0, 21.0, 13.0, 13.0, 0.8, 1.5, 0.1]  # N·m: 2 × the normal 60 s peaks, rounded up
T_PULSE, WATCH_FROM = 30.0, 1.0


def run(t_final: float, pulse_joint: int | None):
    case = CASES["panda"]()
    robot = case.robot
    traj, q0, _, _ = case.reference("evaluation")
    pulses = None if pulse_joint is None else [[T_PULSE, 0.05, pulse_joint, 10.0]]
    ctrl = DisturbanceObserverController(
        robot, case.Lambda1, case.K1, bandwidth=OMEGA_D, compensate=False, threshold=THRESHOLD, detect_after=WATCH_FROM
    )
    return simulate(
        robot, traj, ctrl, LinearVelocityObserver(robot, L_D), t_final=t_final, mode="sampled",
        q0=robot.to_configuration(q0), plant=PinocchioPlant(robot, damping=0.0, friction=0.0, pulses=pulses),
        sensor=Encoder.bits(14),
    )  # fmt: skip


def main() -> None:
    normal = run(60.0, None)
    r = normal.extra["tau_d_hat"]
    peaks = np.abs(r[normal.t >= WATCH_FROM]).max(axis=0)
    print("60 s normal tracking: peak |r| per joint (N·m):", np.round(peaks, 3).tolist())
    print("  false alarm:", normal.info["controller"]["collision"]["detected"])
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.4))
    for joint, ax in zip((5, 3), axes, strict=True):
        res = run(T_PULSE + 0.3, joint)
        hit = res.info["controller"]["collision"]
        delay = None if hit["time"] is None else 1e3 * (hit["time"] - T_PULSE)
        print(f"pulse on {res.joint_names[joint]}: detected {hit['detected']} on {hit['joint']} after {delay:.0f} ms")
        w = (res.t >= T_PULSE - 0.05) & (res.t <= T_PULSE + 0.15)
        t_ms = 1e3 * (res.t[w] - T_PULSE)
        ax.plot(t_ms, res.extra["tau_d_hat"][w, joint], label=f"residual r (joint {joint + 1})")
        ax.plot(t_ms, [10.0 if 0 <= x < 50 else 0.0 for x in t_ms], "k:", label="external torque (10 N·m, 50 ms)")
        ax.axhline(THRESHOLD[joint], color="C3", ls="--", label=f"threshold {THRESHOLD[joint]:g} N·m")
        if delay is not None:
            ax.axvline(delay, color="C2", label=f"detected after {delay:.0f} ms")
        ax.set_xlabel("time from the pulse's start (ms)")
        ax.set_ylabel("torque (N·m)")
        ax.set_title(f"Panda joint {joint + 1}, 14-bit encoders")
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=2)
    fig.tight_layout()
    out = Path(__file__).with_suffix(".png")
    fig.savefig(out, dpi=120)
    print("wrote", out)


if __name__ == "__main__":
    main()
