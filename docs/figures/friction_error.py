"""Figure: steady tracking error of the paper's controller on the paper arm with Coulomb
friction it does not model, against the friction level f_c.

Run from the repository root:  python docs/figures/friction_error.py
Writes docs/figures/friction_error.png and prints the table quoted in the README.

Setup: Case 2 (q_d = sin t on both joints), the paper's gains Λ1 = 2, K1 = 30, L_d = 30,
sampled at 1 kHz (ZOH, RK4 plant), 10 s; the plant is PinocchioPlant with f_c on both joints
(smooth model f_c tanh(q̇ / v_s), v_s = 0.02 rad/s), no damping. Error: max over t ∈ [5, 10] s
of |z1_j| per joint. Envelope: a torque disturbance d against the loop's static stiffness
1 + K1 Λ1 = 61 N·m/rad gives |z1| ≈ f_c / 61.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from armtrack import Robot, simulate
from armtrack.parts.plants import PinocchioPlant
from armtrack.trajectories import paper_case

V_S = 0.02
LEVELS = (0.0, 0.25, 0.5, 1.0, 2.0, 3.0)
STIFFNESS = 1.0 + 30.0 * 2.0  # 1 + K1 Λ1 (N·m/rad)


def steady_errors(robot: Robot) -> np.ndarray:
    out = []
    for f_c in LEVELS:
        plant = PinocchioPlant(robot, friction=f_c, friction_velocity=V_S, damping=0.0)
        res = simulate(robot, paper_case(2), mode="sampled", t_final=10.0, plant=plant, check_stability=False)
        out.append(np.abs(res.tracking_error[res.t >= 5.0]).max(axis=0))
    return np.array(out)


def main() -> None:
    robot = Robot.paper_arm()
    err = steady_errors(robot)
    print(f"{'f_c (N·m)':>10} {'max|z1_1| (rad)':>16} {'max|z1_2| (rad)':>16} {'f_c/61 (rad)':>13}")
    for f_c, (e1, e2) in zip(LEVELS, err, strict=True):
        print(f"{f_c:10.2f} {e1:16.3e} {e2:16.3e} {f_c / STIFFNESS:13.3e}")
    fig, ax = plt.subplots(figsize=(5.5, 3.8), layout="constrained")
    fc = np.array(LEVELS)
    ax.plot(fc, 1e3 * err[:, 0], "o-", label="joint 1")
    ax.plot(fc, 1e3 * err[:, 1], "s-", label="joint 2")
    ax.plot(fc, 1e3 * fc / STIFFNESS, "k--", label=r"envelope $f_c/(1+K_1\Lambda_1)$")
    ax.set_xlabel(r"Coulomb friction $f_c$ (N·m), not modelled by the controller")
    ax.set_ylabel(r"steady $\max_{t\geq 5\,\mathrm{s}} |z_{1,j}|$ (mrad)")
    ax.set_title("Paper arm, Case 2, paper gains, 1 kHz", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend()
    path = Path(__file__).with_suffix(".png")
    fig.savefig(path, dpi=130)
    print(f"wrote {path.name}")


if __name__ == "__main__":
    main()
