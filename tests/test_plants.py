"""PinocchioPlant against independent code: the paper arm's closed form with damping, smooth
Coulomb friction, armature and a disturbance, in a plain-numpy sampled loop written here."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from armtrack import BacksteppingController, LinearVelocityObserver, Robot, simulate, simulate_batch
from armtrack.errors import ConfigError, NonFiniteError, ShapeError
from armtrack.models import closed_form as cf
from armtrack.parts.plants import PinocchioPlant
from armtrack.trajectories import paper_case

LAMBDA1, K1, L_D = 2.0, 30.0, 30.0
B = np.array([0.4, 0.2])  # N·m·s/rad
F_C = np.array([1.5, 0.8])  # N·m
V_S = 0.05  # rad/s
ARM = np.array([0.05, 0.02])  # kg·m²


def disturbance(t: float) -> np.ndarray:
    return np.array([0.5 * np.sin(3.0 * t), -0.3])


def plant_accel(t, q, v, tau, *, b=B, fc=F_C, vs=V_S, arm=ARM, ext=disturbance):
    """(M + diag(I_a)) q̈ = τ + τ_ext − b q̇ − f_c tanh(q̇/v_s) − C q̇ − G, closed form."""
    f = tau - b * v - fc * np.tanh(v / vs) + (0.0 if ext is None else ext(t))
    M = cf.mass_matrix(q) + np.diag(arm)
    return np.linalg.solve(M, f - cf.coriolis_matrix(q, v) @ v - cf.gravity(q))


def numpy_loop(t_final: float, rate: float = 1000.0, **plant) -> np.ndarray:
    """The paper's sampled loop (Euler observer, torque (14) held, RK4 plant), q at every sample."""
    h = 1.0 / rate
    n = round(t_final * rate)
    q, v, q_hat = np.array([0.1, -0.1]), np.zeros(2), np.array([0.1, -0.1])
    out = []
    for k in range(n + 1):
        t = k * h
        qd, vd, ad = np.full(2, np.sin(t)), np.full(2, np.cos(t)), np.full(2, -np.sin(t))
        v_hat = vd + L_D * (q - q_hat)
        z1 = q - qd
        v_r = vd - LAMBDA1 * z1
        tau = cf.mass_matrix(q) @ ad + cf.coriolis_matrix(q, v_hat) @ v_r - z1 - K1 * (v_hat - v_r) + cf.gravity(q)
        out.append(q)
        if k == n:
            break
        q_hat = q_hat + h * v_hat
        a1 = plant_accel(t, q, v, tau, **plant)
        a2 = plant_accel(t + h / 2, q + h / 2 * v, v + h / 2 * a1, tau, **plant)
        a3 = plant_accel(t + h / 2, q + h / 2 * (v + h / 2 * a1), v + h / 2 * a2, tau, **plant)
        a4 = plant_accel(t + h, q + h * (v + h / 2 * a2), v + h * a3, tau, **plant)
        v2, v3, v4 = v + h / 2 * a1, v + h / 2 * a2, v + h * a3
        q = q + h / 6 * (v + 2 * v2 + 2 * v3 + v4)
        v = v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
    return np.array(out)


def full_plant(robot: Robot) -> PinocchioPlant:
    return PinocchioPlant(robot, damping=B, friction=F_C, friction_velocity=V_S, armature=ARM, disturbance=disturbance)


def test_friction_damping_armature_disturbance_match_the_closed_form_loop(paper: Robot) -> None:
    res = simulate(
        paper, paper_case(2), mode="sampled", t_final=3.0, q0=[0.1, -0.1], plant=full_plant(paper),
        check_stability=False,
    )  # fmt: skip
    want = numpy_loop(3.0)
    assert np.abs(res.q - want).max() < 1e-9
    # the effects really act: without them the trajectory differs by far more
    ideal = numpy_loop(3.0, b=0 * B, fc=0 * F_C, arm=0 * ARM, ext=None)
    assert np.abs(ideal - want).max() > 1e-3
    info = res.info["plant"]
    assert info["damping"] == B.tolist() and info["friction"] == F_C.tolist() and info["armature"] == ARM.tolist()


def test_continuous_mode_uses_the_same_plant(paper: Robot) -> None:
    plant = full_plant(paper)
    res = simulate(paper, paper_case(2), mode="continuous", t_final=1.0, q0=[0.1, -0.1], plant=plant, output_dt=0.01)

    def rhs(t, y):
        q, v, q_hat = y[:2], y[2:4], y[4:]
        qd, vd, ad = np.full(2, np.sin(t)), np.full(2, np.cos(t)), np.full(2, -np.sin(t))
        v_hat = vd + L_D * (q - q_hat)
        z1 = q - qd
        v_r = vd - LAMBDA1 * z1
        tau = cf.mass_matrix(q) @ ad + cf.coriolis_matrix(q, v_hat) @ v_r - z1 - K1 * (v_hat - v_r) + cf.gravity(q)
        return np.concatenate([v, plant_accel(t, q, v, tau), v_hat])

    y0 = np.array([0.1, -0.1, 0, 0, 0.1, -0.1])
    sol = solve_ivp(rhs, (0, 1.0), y0, method="DOP853", rtol=1e-11, atol=1e-11, t_eval=res.t)
    assert np.abs(res.q - sol.y[:2].T).max() < 1e-8


def test_armature_adds_to_the_diagonal_of_M(paper: Robot) -> None:
    plant = PinocchioPlant(paper, armature=ARM)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q, v, tau = rng.normal(size=(3, 2))
        want = np.linalg.solve(cf.mass_matrix(q) + np.diag(ARM), tau - cf.coriolis_matrix(q, v) @ v - cf.gravity(q))
        np.testing.assert_allclose(plant.forward_dynamics(0.0, q, v, tau), want, rtol=1e-12, atol=1e-12)


def test_ideal_plant_is_the_default_and_the_urdf_gives_damping_and_friction() -> None:
    panda = Robot.from_example("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    assert PinocchioPlant.ideal(panda).is_ideal
    urdf = PinocchioPlant(panda)
    np.testing.assert_array_equal(urdf.damping, panda.model.damping)  # 0.003 N·m·s/rad in the Panda URDF
    assert np.all(urdf.damping > 0) and not urdf.is_ideal
    assert PinocchioPlant(panda, damping=0.0).is_ideal


def test_ideal_plant_gives_the_default_numbers(paper: Robot) -> None:
    kw = dict(mode="sampled", t_final=1.0, q0=[0.1, -0.1], check_stability=False)
    a = simulate(paper, paper_case(2), **kw)
    b = simulate(paper, paper_case(2), plant=PinocchioPlant.ideal(paper), **kw)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.tau, b.tau)


def test_batch_with_friction_equals_single_runs(paper: Robot) -> None:
    plant = full_plant(paper)
    q0s = np.array([[0.1, -0.1], [-0.2, 0.3]])
    batch = simulate_batch(paper, paper_case(2), q0s=q0s, t_final=1.0, plant=plant)
    for i, q0 in enumerate(q0s):
        one = simulate(paper, paper_case(2), mode="sampled", t_final=1.0, q0=q0, plant=plant, check_stability=False)
        assert np.abs(batch.run(i).q - one.q).max() < 1e-10


def test_stiff_friction_is_refused_with_the_substeps_that_would_do(paper: Robot) -> None:
    plant = PinocchioPlant(paper, friction=5.0, friction_velocity=1e-3)
    with pytest.raises(ConfigError, match=r"too stiff for RK4 .*λ·dt = .*Use substeps ≥ \d+"):
        simulate(paper, paper_case(2), mode="sampled", t_final=0.1, plant=plant)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"damping": -1.0}, ConfigError, r"damping must be finite and ≥ 0"),
        ({"friction": [1.0, 2.0, 3.0]}, ShapeError, r"friction must have shape \(2,\), got shape \(3,\)"),
        ({"friction_velocity": 0.0}, ConfigError, r"friction_velocity must be a positive speed"),
        ({"armature": [0.1, np.nan]}, NonFiniteError, r"armature"),
    ],
)
def test_bad_plant_parameters(paper: Robot, kwargs: dict, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        PinocchioPlant(paper, **kwargs)


def test_plant_of_another_robot_is_refused(paper: Robot) -> None:
    panda = Robot.from_example("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    with pytest.raises(ShapeError, match=r"plant was built for robot"):
        simulate(paper, paper_case(2), plant=PinocchioPlant.ideal(panda), t_final=0.1)


def test_controller_keeps_its_own_model(paper: Robot) -> None:
    """Mismatch: a controller with 20 % heavier links on the plant with friction stays bounded.

    Envelope: the unmodelled torque is dominated by 20 % of gravity (≈ 0.2 × 37 N·m on joint 1)
    plus friction and disturbance (≈ 2.5 N·m); the loop's static stiffness against a torque is
    about 1 + K1 Λ1 = 61 N·m/rad, so the steady error is of order 10 / 61 ≈ 0.16 rad."""
    ctrl = BacksteppingController(paper.with_scaled_inertia(1.2))
    obs = LinearVelocityObserver(paper.with_scaled_inertia(1.2))
    res = simulate(paper, paper_case(2), ctrl, obs, mode="sampled", t_final=6.0, plant=full_plant(paper))
    err = res.metrics(settle_time=4.0).max_tracking_error
    assert 0.05 < err < 0.3
    assert res.info["controller"] == "BacksteppingController" and not res.info["plant"]["ideal"]


def test_unmodelled_friction_leaves_a_steady_error_of_fc_over_the_loop_stiffness(paper: Robot) -> None:
    """Envelope: the friction torque f_c against the loop's static stiffness 1 + K1 Λ1 = 61 N·m/rad
    (paper gains) gives a steady error |z1| ≈ f_c / 61, proportional to f_c."""
    f_c = 1.0
    plant = PinocchioPlant(paper, friction=f_c, friction_velocity=0.02, damping=0.0)
    res = simulate(paper, paper_case(2), mode="sampled", t_final=8.0, plant=plant, check_stability=False)
    err = np.abs(res.tracking_error[res.t >= 5.0]).max(axis=0)
    np.testing.assert_allclose(err, f_c / (1.0 + K1 * LAMBDA1), rtol=0.05)
