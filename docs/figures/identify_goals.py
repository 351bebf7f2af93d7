"""The identification goals of the README, measured: a MuJoCo-simulated Panda whose URDF differs
from the controller's, identified from a 40 s excitation at 1 kHz (18-bit encoders, torque
noise), predicts the torque of a different 20 s motion; and the time to identify 60 s at 1 kHz.

Run from the repository root (a few minutes):  python docs/figures/identify_goals.py [OUT] [MIN_VELOCITY]
(MIN_VELOCITY: the fit's rows, a speed in rad/s or auto, the default)
Writes OUT (default armtrack-out/identify_goals/) with the identification folder and prints the
numbers quoted in the README.

The true arm: the Panda's URDF (fingers locked) with every link's mass ×(1 + 0.08 j)·(−1)^j-ish
(alternately heavier and lighter), its centre of mass moved 1 cm and its inertia ×1.15, plus
joint damping 0.3 N·m·s/rad, MuJoCo dry friction (frictionloss) 0.6 … 0.2 N·m and rotor
inertia 0.2 … 0.05 kg·m², simulated by MujocoPlant (RK4, 1 kHz). The controller (eq. 14, with
the observer eq. 15) runs on the nominal URDF. The log keeps q quantised at 18 bits per turn and
τ plus white noise of 0.05 N·m.
"""

from __future__ import annotations

import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from armtrack import BacksteppingController, LinearVelocityObserver, Robot, simulate
from armtrack.identify import IdentifySettings, MotionLog, identify
from armtrack.identify import report as id_report
from armtrack.identify.excitation import ExcitationSettings, design_excitation
from armtrack.parts.plants.mujoco import MujocoPlant
from armtrack.trajectories import Sinusoid

FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]
H = 1e-3
BITS, TORQUE_NOISE = 18, 0.05
DAMPING = [0.3] * 7
FRICTION = [0.6, 0.6, 0.5, 0.5, 0.3, 0.3, 0.2]
ARMATURE = [0.2, 0.2, 0.15, 0.15, 0.08, 0.08, 0.05]
K1 = [15.0, 28.0, 14.0, 10.0, 2.0, 2.0, 1.0]  # N·m·s/rad: stiff enough that the wrist slides


def true_urdf(nominal: Robot, path: Path) -> None:
    """The Panda's URDF with the moving links' masses, centres of mass and inertias changed."""
    root = ET.fromstring(nominal.urdf_path.read_text())
    for j, link in enumerate(root.findall("link")):
        inertial = link.find("inertial")
        if inertial is None or not link.get("name", "").startswith("panda_link") or link.get("name") == "panda_link0":
            continue
        scale = 1.0 + 0.08 * (1 if j % 2 else -1)
        mass = inertial.find("mass")
        mass.set("value", repr(float(mass.get("value")) * scale))
        origin = inertial.find("origin")
        xyz = [float(v) + 0.01 for v in origin.get("xyz", "0 0 0").split()]
        origin.set("xyz", " ".join(repr(v) for v in xyz))
        inertia = inertial.find("inertia")
        for key in ("ixx", "iyy", "izz", "ixy", "ixz", "iyz"):
            inertia.set(key, repr(float(inertia.get(key)) * 1.15))
    path.write_text(ET.tostring(root, encoding="unicode"))


def log_of(robot: Robot, plant, trajectory, t_final: float, seed: int) -> MotionLog:
    res = simulate(robot, trajectory, BacksteppingController(robot, 5.0, K1), LinearVelocityObserver(robot, 30.0),
                   plant=plant, mode="sampled", rate=1 / H, t_final=t_final, q0=trajectory.evaluate(0)[0],
                   check_stability=False)  # fmt: skip
    rng = np.random.default_rng(seed)
    step = 2 * np.pi / 2**BITS
    return MotionLog(res.t, np.round(res.q / step) * step, res.tau + TORQUE_NOISE * rng.standard_normal(res.tau.shape),
                     robot.joint_names, source=f"simulated {type(trajectory).__name__} {t_final:g} s")  # fmt: skip


def main(out: Path, min_velocity: float | str = "auto") -> None:
    out.mkdir(parents=True, exist_ok=True)
    nominal = Robot.from_example("panda", locked_joints=FINGERS)
    true_urdf(nominal, out / "true_panda.urdf")
    true_arm = Robot.from_urdf(out / "true_panda.urdf", locked_joints=FINGERS)
    plant = MujocoPlant(true_arm, damping=DAMPING, friction=FRICTION, armature=ARMATURE)
    start = nominal.to_coordinates(nominal.reference_configuration())
    clock = time.perf_counter()
    series, design = design_excitation(nominal, ExcitationSettings(duration=60.0, start=tuple(start), amplitude=0.6))
    print(
        f"excitation designed in {time.perf_counter() - clock:.1f} s: condition number {design['condition_number']:.3g}"
    )
    excite = log_of(nominal, plant, series, 60.0, seed=1)
    check = log_of(nominal, plant, Sinusoid(offset=start, amplitude=0.25, frequency=np.linspace(0.15, 0.4, 7),
                                           phase=np.linspace(0, 2, 7)), 20.0, seed=2)  # fmt: skip
    first40 = MotionLog(excite.t[:40001], excite.q[:40001], excite.tau[:40001], excite.joint_names, source="40 s")
    settings = IdentifySettings(torque_shift=H / 2, min_velocity=min_velocity)
    result = identify([first40], nominal, settings, band=series.band)
    validation = result.validate(check)
    id_report.write(result, out / "identified", validation=validation, overwrite=True)
    d = validation.to_dict()
    for name, e in (("identified", d["identified"]), ("nominal URDF", d["nominal"])):
        overall, per_joint = 100 * e["overall_relative_rms_error"], np.round(100 * np.array(e["relative_rms_error"]), 2)
        print(
            f"{name:>13}: torque RMS error on the other motion {overall:.2f} % overall, per joint {per_joint.tolist()} %"
        )
    moving = d["moving_samples"]
    thresholds = np.round(result.row_thresholds[0], 4).tolist()
    print(
        f"  on the samples where the joint moves (≥ {thresholds} rad/s, min_velocity = {min_velocity}; share "
        f"{np.round(moving['share'], 3).tolist()}): per joint {np.round(100 * np.array(moving['identified']), 2).tolist()} %"
    )
    reg = result.regressor
    print(
        f"  Coulomb law per joint: v_s {np.round(reg.v_s, 4).tolist()} rad/s, lead {np.round(1e3 * reg.lead, 2).tolist()} "
        f"ms, shape {['ramp' if r else 'tanh' for r in reg.ramp]}"
    )
    terms = result.joint_terms()
    for key, truth in (("damping", DAMPING), ("friction", FRICTION), ("armature", ARMATURE)):
        print(f"  {key}: identified {np.round(terms[key], 3).tolist()}, true {truth}")
    times = []
    for _ in range(3):  # 60 s at 1 kHz, 7 joints, the default (consistent) fit
        clock = time.perf_counter()
        identify([excite], nominal, settings, band=series.band)
        times.append(time.perf_counter() - clock)
    print(
        f"identify 60 s at 1 kHz of the 7-joint Panda: {np.median(times):.2f} s (median of 3: {np.round(times, 2).tolist()})"
    )


if __name__ == "__main__":
    # python docs/figures/identify_goals.py [OUT] [MIN_VELOCITY]: the fit's rows, a speed (rad/s) or auto
    out_dir = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("armtrack-out/identify_goals")
    main(out_dir, (sys.argv[2] if sys.argv[2] == "auto" else float(sys.argv[2])) if len(sys.argv) > 2 else "auto")
