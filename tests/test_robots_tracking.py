"""The closed loop (eqs. 1, 14, 15, continuous mode) on real arms from example-robot-data.

Each arm tracks a smooth sinusoid about a posture inside its joint limits (checked here by
sampling), starting 0.08 rad off the reference on every joint with q̇(0) = 0 and q̂(0) = q(0),
with the paper's gains Λ1 = 2 I, K1 = 30 I, L_d = 30 I (they work on all five arms in the
continuous loop; no mass scaling is needed there). Expected behaviour, from the linearised
error dynamics of one joint with inertia m,

    ż1 = −λ z1 + z2,    m ż2 = m λ ż1 − z1 − k z2    (λ = Λ1, k = K1, ideal observer)

whose slow eigenvalue is ≈ −(λ + 1/k) ≈ −2.03 1/s when k/m ≫ λ: ‖z1‖ decays at about
2 1/s (measured 1.91–1.95 1/s), so from ‖z1(0)‖ ≈ 0.2 rad it is below 1e-3 rad after a 4 s
transient (measured 7e-5 to 9e-5 rad).

Also: a URDF loaded by path finds its ``package://`` meshes when package_dirs is given, and
says to give package_dirs when it is not.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from armtrack import BacksteppingController, LinearVelocityObserver, Robot, simulate
from armtrack.errors import ArmtrackFileNotFoundError
from armtrack.experiment import experiment_from_dict
from armtrack.models.examples import example_paths
from armtrack.trajectories import Sinusoid

T_FINAL = 6.0  # s
SETTLE = 4.0  # s: the tracking error is checked over [SETTLE, T_FINAL]
OFFSET = 0.08  # rad, initial error on every joint (alternating sign)
TOLERANCE = 1e-3  # rad, on max ‖z1‖ after SETTLE

#: robot → (locked joints, posture (rad), amplitude per joint (rad))
ARMS = {
    # panda.srdf "default" posture
    "panda": (
        ("panda_finger_joint1", "panda_finger_joint2"),
        [0.0, -0.785398, 0.0, -2.35619, 0.0, 1.5707, 0.785398],
        [0.2] * 7,
    ),
    "ur5": ((), [0.0, -1.2, 1.2, -1.57, -1.57, 0.0], [0.2] * 6),
    # joints 1, 4, 6 are continuous; joint 4 swings across π (3.0 ± 0.3 rad)
    "kinova": ((), [1.5707, 2.618, 4.7124, 3.0, 2.618, 0.0], [0.3, 0.2, 0.2, 0.3, 0.2, 0.3]),
    "z1": (("jointGripper",), [0.0, 1.0, -1.0, 0.0, 0.0, 0.0], [0.2] * 6),
    "xarm7": ((), [0.0, 0.3, 0.0, 1.0, 0.0, 1.0, 0.0], [0.2] * 7),
}


def _reference(robot: Robot, posture: list[float], amplitude: list[float]) -> Sinusoid:
    n = robot.nv
    return Sinusoid(
        offset=posture,
        amplitude=amplitude,
        frequency=np.linspace(0.2, 0.3, n),  # Hz, a different one per joint
        phase=np.linspace(0.0, 1.0, n),  # rad
    )


def _outside(q: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> list[int]:
    return np.flatnonzero(((q < lo) | (q > hi)).any(axis=0)).tolist()


@pytest.mark.slow
@pytest.mark.parametrize("name", list(ARMS))
def test_tracking_on_real_arms(name: str) -> None:
    locked, posture, amplitude = ARMS[name]
    robot = Robot.from_example(name, locked_joints=locked)
    traj = _reference(robot, posture, amplitude)

    # the reference stays inside the joint limits (continuous joints: ±inf) over [0, T_FINAL]
    lo, hi = robot.position_limits
    assert np.all(lo < hi)  # every limited joint has a real range (none left unset as [0, 0])
    ts = np.linspace(0.0, T_FINAL, 6001)
    q_d, v_d, _ = traj.evaluate_many(ts)
    assert np.all(q_d >= lo) and np.all(q_d <= hi), f"q_d leaves the limits on joints {_outside(q_d, lo, hi)}"
    v_max = robot.velocity_limits  # and below the URDF's velocity limits
    assert np.all(np.abs(v_d).max(axis=0) <= np.where(v_max > 0, v_max, np.inf))
    theta0 = traj.evaluate(0.0)[0] + OFFSET * (-1.0) ** np.arange(robot.nv)
    assert np.all(theta0 >= lo) and np.all(theta0 <= hi)

    result = simulate(
        robot,
        traj,
        BacksteppingController(robot, 2.0, 30.0),
        LinearVelocityObserver(robot, 30.0),
        t_final=T_FINAL,
        q0=robot.to_configuration(theta0),
    )
    # z1 = q ⊖ q_d on the configuration manifold, computed here from the recorded coordinates
    z1 = np.array(
        [
            robot.difference(robot.to_configuration(qr), robot.to_configuration(q))
            for q, qr in zip(result.q, result.q_ref, strict=True)
        ]
    )
    norm = np.linalg.norm(z1, axis=1)
    # the arm itself, not only its reference, stays inside the limits through the transient
    assert np.all(result.q >= lo) and np.all(result.q <= hi), f"q leaves the limits on {_outside(result.q, lo, hi)}"
    assert norm[0] == pytest.approx(OFFSET * np.sqrt(robot.nv), rel=1e-9)
    after = result.t >= SETTLE
    assert norm[after].max() < TOLERANCE

    # exponential decay at about λ(Λ1) + 1/k ≈ 2 1/s (least squares on log ‖z1‖ over [1, 5] s)
    fit = (result.t >= 1.0) & (result.t <= 5.0)
    rate = -np.polyfit(result.t[fit], np.log(norm[fit]), 1)[0]
    print(f"{name}: max ‖z1‖ over t ≥ {SETTLE:g} s = {norm[after].max():.3e} rad, rate {rate:.3f} 1/s")
    assert 1.6 < rate < 2.6, rate

    # the observer has converged too: ‖q̇ − q̂̇‖ small after the transient
    assert np.linalg.norm(result.v - result.v_hat, axis=1)[after].max() < 1e-2


# ---------------------------------------------------------------------- package:// meshes
def test_package_meshes_resolve_with_package_dirs(monkeypatch: pytest.MonkeyPatch) -> None:
    for var in ("ROS_PACKAGE_PATH", "AMENT_PREFIX_PATH"):
        monkeypatch.delenv(var, raising=False)
    urdf, _, share = example_paths("ur5")
    assert "package://example-robot-data/" in urdf.read_text()
    geom = Robot.from_urdf(urdf, package_dirs=[share]).visual_model()
    assert geom.ngeoms >= 6
    for obj in geom.geometryObjects:
        assert Path(obj.meshPath).is_file(), obj.meshPath
    with pytest.raises(ArmtrackFileNotFoundError, match=r"package://example-robot-data/.*pass package_dirs=\[DIR\]"):
        Robot.from_urdf(urdf).visual_model()


def test_experiment_package_dirs_are_relative_to_the_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    for var in ("ROS_PACKAGE_PATH", "AMENT_PREFIX_PATH"):
        monkeypatch.delenv(var, raising=False)
    urdf, _, share = example_paths("ur5")
    (tmp_path / "share").symlink_to(share, target_is_directory=True)
    table = {"urdf": str(urdf), "package_dirs": ["share"]}
    exp = experiment_from_dict({"robot": table, "trajectory": {"family": "sinusoid"}}, base_dir=tmp_path)
    assert exp.robot.package_dirs == (tmp_path / "share",)
    assert exp.robot.visual_model().ngeoms >= 6
    bare = experiment_from_dict({"robot": {"urdf": str(urdf)}, "trajectory": {"family": "sinusoid"}})
    with pytest.raises(ArmtrackFileNotFoundError, match=r"package_dirs"):
        bare.robot.visual_model()
