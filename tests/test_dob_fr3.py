"""The disturbance observer's FR3 experiment (examples/drive_fr3_dob.toml) on a plant it does
not model, offline: the FR3's URDF and flange load (as franky-sim reports them) on MuJoCo with
rotor inertia, joint damping and dry friction (``frictionloss``, which makes joints stick) of
this test's own choosing, the torque applied one sample late and limited to 1 N·m per sample,
as in the drive (docs/compare.md, "The disturbance observer on franky-sim").

What it holds: the example tracks at least 10× better than the paper scheme with
drive_fr3.toml's gains and no friction values (the issue's franky-sim goal, here on a plant
whose values are known), and its gains are stable on the nominal rigid model with that sample
of delay too, so the loop does not rely on the unmodelled rotor inertia to be stable.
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
    this model as well as against the heavier arm (docs/compare.md)."""
    rms, _ = _run("drive_fr3_dob.toml", fr3_urdf, {"type": "ideal"})
    assert rms < 1e-3
