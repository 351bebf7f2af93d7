"""MujocoPlant: MuJoCo's compilation of the URDF against Pinocchio's, and the closed loop on both.

Expected values come from Pinocchio (an independent implementation of the same rigid-body
dynamics) and from closed forms (M + diag(a), q̈ = M⁻¹(τ − b − B q̇)), never from MuJoCo.
"""

from __future__ import annotations

import numpy as np
import pytest

from armtrack import simulate
from armtrack.errors import ConfigError, PlantMismatchError, ShapeError, UnknownNameError
from armtrack.gains import Gain
from armtrack.parts.controllers import BacksteppingController
from armtrack.parts.observers import LinearVelocityObserver
from armtrack.parts.plants import PinocchioPlant
from armtrack.robot import Robot
from armtrack.trajectories import Sinusoid

mujoco = pytest.importorskip("mujoco")
from armtrack.parts.plants.mujoco import MujocoPlant  # noqa: E402


@pytest.mark.parametrize(
    ("name", "lock"),
    [
        ("panda", {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}),  # welded away from 0
        ("kinova", {}),  # continuous joints: MuJoCo's angle ↔ Pinocchio's (cos, sin)
        ("z1", {"jointGripper": -0.6}),  # a locked hinge, rotated before welding
        ("ur5", {}),
    ],
)
def test_mujoco_dynamics_equal_pinocchio(name: str, lock: dict[str, float]) -> None:
    robot = Robot.from_example(name, locked_joints=lock)
    plant = MujocoPlant(robot, damping=0.0, friction=0.0, check_states=16, seed=3)
    report = plant.consistency
    assert report.states == 16
    assert report.mass_matrix < 1e-13 and report.bias < 1e-13 and report.passive == 0.0
    rng = np.random.default_rng(11)  # other states than the load-time check's
    q, v = robot.random_configuration(rng), rng.normal(size=robot.nv)
    np.testing.assert_allclose(plant.mass_matrix(q), robot.mass_matrix(q), rtol=0, atol=1e-12)
    np.testing.assert_allclose(plant.bias(q, v), robot.inverse_dynamics(q, v, np.zeros(robot.nv)), atol=1e-11)


def test_paper_arm_matches_the_closed_form() -> None:
    from armtrack.models import closed_form as arm

    plant = MujocoPlant(Robot.paper_arm())
    q, v = np.array([0.4, -1.1]), np.array([0.7, -0.3])
    np.testing.assert_allclose(plant.mass_matrix(q), arm.mass_matrix(q), rtol=1e-12)
    np.testing.assert_allclose(plant.bias(q, v), arm.coriolis_matrix(q, v) @ v + arm.gravity(q), rtol=1e-12)


def test_armature_adds_to_the_diagonal_and_damping_to_the_forces(panda: Robot) -> None:
    a = np.linspace(0.1, 0.4, panda.nv)  # kg·m²
    b = np.linspace(0.5, 2.0, panda.nv)  # N·m·s/rad
    plant = MujocoPlant(panda, armature=a, damping=b, friction=0.0)
    assert plant.consistency.mass_matrix < 1e-13 and plant.consistency.passive < 1e-13
    rng = np.random.default_rng(5)
    q, v, tau = panda.random_configuration(rng), rng.normal(size=7), rng.normal(size=7)
    M = panda.mass_matrix(q) + np.diag(a)
    np.testing.assert_allclose(plant.mass_matrix(q), M, rtol=0, atol=1e-12)
    expected = np.linalg.solve(M, tau - panda.inverse_dynamics(q, v, np.zeros(7)) - b * v)
    np.testing.assert_allclose(plant.forward_dynamics(0.0, q, v, tau), expected, rtol=1e-10, atol=1e-10)


def test_urdf_damping_is_kept_unless_overridden(panda: Robot) -> None:
    # panda.urdf writes <dynamics damping="0.003"/> on its arm joints
    assert np.allclose(MujocoPlant(panda).damping, 0.003)
    assert np.allclose(MujocoPlant(panda, damping=0.5).damping, 0.5)


def test_a_model_mujoco_does_not_share_is_refused_with_numbers(panda: Robot) -> None:
    heavier = panda.with_scaled_inertia(1.2)  # Pinocchio's model ≠ the URDF MuJoCo reads
    with pytest.raises(PlantMismatchError, match=r"M\(q\) \+ diag\(armature\).*relative difference"):
        MujocoPlant(heavier)


def test_one_held_torque_step_is_pinocchio_plants_rk4(panda: Robot) -> None:
    plant = MujocoPlant(panda, damping=0.0, friction=0.0)
    rng = np.random.default_rng(2)
    q, v, tau = panda.random_configuration(rng), rng.normal(size=7), 5 * rng.normal(size=7)
    q_pin, v_pin, _ = PinocchioPlant.ideal(panda).step(0.0, q, v, tau, 1e-3)
    q_mj, v_mj, dx = plant.step(0.0, q, v, tau, 1e-3)
    np.testing.assert_allclose(dx, q_mj - q, rtol=0, atol=1e-15)
    np.testing.assert_allclose(q_mj, q_pin, rtol=0, atol=1e-14)
    np.testing.assert_allclose(v_mj, v_pin, rtol=0, atol=1e-12)


@pytest.mark.slow
def test_closed_loop_on_mujoco_equals_pinocchio_over_10_s(panda: Robot) -> None:
    """Ideal Panda (fingers locked, no damping), 10 s at 1 kHz: the two plants agree to 1e-8 rad."""
    offset = panda.to_coordinates(panda.reference_configuration())
    traj = Sinusoid(offset=offset, amplitude=0.2, frequency=0.25)
    q0 = panda.to_configuration(offset + 0.05)
    K1 = Gain.of(30.0 * np.diag(panda.mass_matrix(q0)), 7, "K1")
    ctrl, obs = BacksteppingController(panda, 2.0, K1), LinearVelocityObserver(panda, 30.0)
    run = {"t_final": 10.0, "mode": "sampled", "rate": 1000.0, "q0": q0}
    on_pinocchio = simulate(panda, traj, ctrl, obs, plant=PinocchioPlant.ideal(panda), **run)
    on_mujoco = simulate(panda, traj, ctrl, obs, plant=MujocoPlant(panda, damping=0.0, friction=0.0), **run)
    gap = np.abs(on_mujoco.q - on_pinocchio.q).max()
    print(f"max |q_mujoco − q_pinocchio| over 10 s: {gap:.3e} rad")
    assert gap < 1e-8, gap
    assert on_mujoco.info["plant"]["type"] == "mujoco"
    assert np.abs(on_pinocchio.tracking_error[-1000:]).max() < 1e-3  # it did track


def test_continuous_mode_runs_on_mujocos_forward_dynamics(paper: Robot) -> None:
    """The ODE on MujocoPlant.forward_dynamics equals the one on Pinocchio's ABA (DOP853, 1e-10)."""
    from armtrack.trajectories import paper_case

    plant = MujocoPlant(paper, damping=0.0, friction=0.0)
    a = simulate(paper, paper_case(2), t_final=2.0, plant=plant, q0=[0.3, -0.2])
    b = simulate(paper, paper_case(2), t_final=2.0, q0=[0.3, -0.2])
    assert np.abs(a.q - b.q).max() < 1e-8


def test_damping_on_both_plants_agrees(panda: Robot) -> None:
    """Viscous damping is the same physics in both: one held-torque RK4 step agrees to round-off."""
    rng = np.random.default_rng(8)
    q, v, tau = panda.random_configuration(rng), rng.normal(size=7), rng.normal(size=7)
    b, a = np.linspace(0.1, 1.0, 7), np.full(7, 0.05)
    mine = MujocoPlant(panda, damping=b, friction=0.0, armature=a).step(0.0, q, v, tau, 1e-3)
    theirs = PinocchioPlant(panda, damping=b, friction=0.0, armature=a).step(0.0, q, v, tau, 1e-3)
    for x, y in zip(mine, theirs, strict=True):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-13)


def test_the_per_run_form_gives_the_steps_numbers(kinova: Robot) -> None:
    plant = MujocoPlant(kinova, damping=0.2, friction=0.0)  # continuous joints: angle ↔ (cos, sin)
    rng = np.random.default_rng(9)
    q, v, tau = kinova.random_configuration(rng), rng.normal(size=6), rng.normal(size=6)
    run = plant.start(1e-3, 2)
    for x, y in zip(run.step(0.0, q, v, tau), plant.step(0.0, q, v, tau, 1e-3, 2), strict=True):
        np.testing.assert_array_equal(x, y)


def test_mujocos_first_order_integrator_is_further_off(panda: Robot) -> None:
    """Why RK4: semi-implicit Euler over one 1 ms period is off by O(h²) ≫ round-off."""
    rng = np.random.default_rng(4)
    q, v, tau = panda.random_configuration(rng), rng.normal(size=7), rng.normal(size=7)
    _, v_pin, _ = PinocchioPlant.ideal(panda).step(0.0, q, v, tau, 1e-3)
    _, v_eu, _ = MujocoPlant(panda, damping=0.0, integrator="euler").step(0.0, q, v, tau, 1e-3)
    assert np.abs(v_eu - v_pin).max() > 1e-6


def test_bad_options_are_refused(panda: Robot) -> None:
    with pytest.raises(UnknownNameError, match="unknown MuJoCo integrator 'rk45'; valid: rk4, euler"):
        MujocoPlant(panda, integrator="rk45")
    with pytest.raises(ConfigError, match=r"damping must be ≥ 0 on every joint"):
        MujocoPlant(panda, damping=-1.0)
    with pytest.raises(ShapeError, match=r"armature must have shape \(7,\)"):
        MujocoPlant(panda, armature=[0.1, 0.2])
    with pytest.raises(ConfigError, match="substeps must be a whole number"):
        MujocoPlant(panda).step(0.0, panda.neutral(), np.zeros(7), np.zeros(7), 1e-3, substeps=0)


def test_contacts_keep_the_collision_meshes_and_not_the_inertias(panda: Robot) -> None:
    plant = MujocoPlant(panda, contacts=True, damping=0.0, friction=0.0)
    assert plant.model.ngeom > 0 and MujocoPlant(panda).model.ngeom == 0
    assert plant.consistency.mass_matrix < 1e-13  # inertias still the URDF's, not the meshes'


def test_a_constant_disturbance_is_a_torque_added(panda: Robot) -> None:
    rng = np.random.default_rng(12)
    q, v, tau, ext = panda.random_configuration(rng), rng.normal(size=7), rng.normal(size=7), rng.normal(size=7)
    disturbed = MujocoPlant(panda, damping=0.0, friction=0.0, disturbance=ext)
    plain = MujocoPlant(panda, damping=0.0, friction=0.0)
    for x, y in zip(disturbed.step(0.0, q, v, tau, 1e-3), plain.step(0.0, q, v, tau + ext, 1e-3), strict=True):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-15)
    for x, y in zip(disturbed.start(1e-3).step(0.0, q, v, tau), plain.step(0.0, q, v, tau + ext, 1e-3), strict=True):
        np.testing.assert_allclose(x, y, rtol=0, atol=1e-15)
    np.testing.assert_allclose(disturbed.forward_dynamics(0.0, q, v, tau), plain.forward_dynamics(0.0, q, v, tau + ext))
    with pytest.raises(ConfigError, match=r"disturbance\(0\) must return 7 finite numbers"):
        MujocoPlant(panda, disturbance=lambda t: np.zeros(3)).step(0.0, q, v, tau, 1e-3)


def test_a_batch_runs_on_mujoco_one_run_at_a_time(paper: Robot) -> None:
    from armtrack import simulate_batch
    from armtrack.trajectories import paper_case

    q0s = np.array([[0.1, 0.2], [0.3, -0.2], [0.0, 0.5]])
    on_mujoco = simulate_batch(
        paper, paper_case(2), q0s=q0s, t_final=1.0, plant=MujocoPlant(paper, damping=0.0, friction=0.0)
    )
    on_pinocchio = simulate_batch(paper, paper_case(2), q0s=q0s, t_final=1.0)
    assert np.abs(on_mujoco.q - on_pinocchio.q).max() < 1e-12
