"""Compensation from position only: the stateful controllers (disturbance observer on q̂̇,
integral and adaptive backstepping), the friction feed-forward part, the plant's torque pulses.

Expected values come from closed forms or plain-numpy arithmetic written here: the residual's
first-order response, eq. (14)'s steady offset under a constant torque, a payload's gravity
torque, the pseudo-inertia's definition. Runs are short (≤ 2 s of simulated time).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from armtrack import Robot, simulate
from armtrack.errors import ArmtrackError, ConfigError
from armtrack.models.friction import FrictionModel
from armtrack.parts.controllers import BacksteppingController, FrictionCompensated
from armtrack.parts.controllers.adaptive import AdaptiveBacksteppingController, parameters_of, pseudo_inertias
from armtrack.parts.controllers.disturbance_observer import DisturbanceObserverController, payload_mass
from armtrack.parts.controllers.feedforward import BacksteppingFrictionFeedforward
from armtrack.parts.controllers.integral import IntegralBacksteppingController
from armtrack.parts.controllers.stateful import StatefulRun
from armtrack.parts.observers import LinearVelocityObserver
from armtrack.parts.observers.true_velocity import TrueVelocity
from armtrack.parts.plants import PinocchioPlant
from armtrack.parts.plants.pulses import TorquePulses
from armtrack.parts.registry import CONTROLLERS, PLANTS
from armtrack.reference import Reference
from armtrack.simulation import simulate_batch
from armtrack.trajectories import Sinusoid, paper_case
from armtrack.trajectories.fourier import FourierSeries

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.fixture(scope="module")
def arm() -> Robot:
    return Robot.paper_arm()


def _stateful(arm: Robot) -> list:
    return [
        DisturbanceObserverController(arm, bandwidth=20.0, threshold=50.0),
        IntegralBacksteppingController(arm, Lambda_I=2.0, limits=[30.0, 10.0]),
        AdaptiveBacksteppingController(arm, gamma=0.5, friction_velocity=0.05, leakage=2.0),
    ]


class _Generic(StatefulRun):
    """The plain rule: torque_with and state_step, one sample at a time."""


def _generic_copy(ctrl):
    cls = type(ctrl)
    sub = type("Generic" + cls.__name__, (cls,), {"start": lambda self, h: _Generic(self, h)})
    out = sub.__new__(sub)
    out.__dict__.update(ctrl.__dict__)
    return out


@pytest.mark.parametrize("index", [0, 1, 2], ids=["disturbance_observer", "integral", "adaptive"])
def test_per_run_form_is_the_rule_and_batch_is_per_run(arm, index):
    """The fast per-run form equals torque_with/state_step sample by sample (1e-12 rad), and a
    batch of two (LoopedControllerBatch, advanced by the loop) equals the single runs."""
    traj = paper_case(2)
    ctrl = _stateful(arm)[index]
    plant = PinocchioPlant(arm, damping=0.3, friction=0.5, friction_velocity=0.05)
    obs = LinearVelocityObserver(arm, 100.0)
    kw = dict(t_final=0.6, mode="sampled", plant=plant)
    fast = simulate(arm, traj, ctrl, obs, **kw)
    plain = simulate(arm, traj, _generic_copy(ctrl), obs, **kw)
    assert np.max(np.abs(fast.q - plain.q)) < 1e-12
    assert np.max(np.abs(fast.tau - plain.tau)) < 1e-9
    q0s = [np.zeros(2), np.array([0.05, -0.05])]
    batch = simulate_batch(arm, traj, q0s=q0s, controllers=[ctrl, ctrl], observers=[obs, obs], t_final=0.6, plant=plant)
    for i, q0 in enumerate(q0s):
        one = simulate(arm, traj, ctrl, obs, q0=q0, **kw)
        assert np.max(np.abs(batch.q[i] - one.q)) < 1e-12


def test_residual_is_a_first_order_filter_of_a_constant_torque(arm):
    """With q̂̇ = q̇, a reference at rest and a constant external torque d, the first stage is
    r₁,ₖ = (1 − (1 − ω h)ᵏ) d (closed form; the model on the reference differs from the arm's by
    O(z1) terms, z1 ≤ |d|/(1 + K1 Λ1) here); the second stage, filtered once more, lags it."""
    d = np.array([3.0, -1.5])
    h, w = 1e-3, 40.0
    hold = Sinusoid(offset=[0.3, 0.2], amplitude=0.0, frequency=0.1)
    ctrl = DisturbanceObserverController(arm, bandwidth=w, compensate=False)
    res = simulate(
        arm, hold, ctrl, TrueVelocity(arm), t_final=0.2, mode="sampled", q0=arm.to_configuration([0.3, 0.2]),
        plant=PinocchioPlant(arm, damping=0.0, friction=0.0, disturbance=d),
    )  # fmt: skip
    k = np.arange(len(res.t))[:, None]
    expected = (1.0 - (1.0 - w * h) ** k) * d
    assert np.max(np.abs(res.extra["tau_d_hat"] - expected)) < 2e-3 * np.max(np.abs(d))
    assert res.info["controller"]["disturbance_observer"]["bandwidth"] == [w, w]


def _start_impulse(arm: Robot, **kw) -> tuple[np.ndarray, np.ndarray, dict]:
    """∫ r dt and ∫ φ r dt (N·m·s) over the first 0.1 s (10/ω_d) of Case 2 from rest, ω_d = 100,
    L_d = 300, 1 kHz, the rigid arm and an exact model (τ_d = 0)."""
    h = 1e-3
    ctrl = DisturbanceObserverController(arm, bandwidth=100.0, **kw)
    res = simulate(arm, paper_case(2), ctrl, LinearVelocityObserver(arm, 300.0), t_final=0.1, mode="sampled")
    r = res.extra["tau_d_hat"]
    phi = np.array([ctrl.fade(t) for t in res.t])[:, None]
    return h * r.sum(axis=0), h * (phi * r).sum(axis=0), res.info


def test_the_residual_carries_the_observers_start_momentum(arm):
    """With τ_d = 0 the residual is the filtered e of eq. (5.2), e = −d/dt[M̂ ṽ] + …, so its
    integral over the observer's start transient is the momentum M(q₀) ṽ(0) (ṽ(0) = q̇(0) − q̂̇(0)
    = −q̇_d(0), since q̂(0) = q(0)): M(0) (−1, −1) of the paper's closed form, within 3 %."""
    m1 = m2 = 5.0
    l1, lc1, lc2, i1, i2 = 0.5, 0.25, 0.25, 0.104, 0.104
    m11 = m1 * lc1**2 + i1 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2) + i2
    m12 = m2 * l1 * lc2 + m2 * lc2**2 + i2
    m22 = m2 * lc2**2 + i2
    expected = -np.array([m11 + m12, m12 + m22])  # M(q = 0) ṽ(0), ṽ(0) = −q̇_d(0) = −(1, 1) rad/s
    impulse, _, _ = _start_impulse(arm, compensate=False)
    assert np.allclose(impulse, expected, rtol=0.03)


def test_fade_in_leaves_out_the_start_impulse(arm):
    """Compensated without a fade, the torque takes the whole start momentum (within 3 %); faded
    in over T_f = 10/ω_d, under 10 % of it."""
    _, applied, _ = _start_impulse(arm)
    momentum = _start_impulse(arm, compensate=False)[0]
    assert np.allclose(applied, momentum, rtol=0.03)
    _, faded, _ = _start_impulse(arm, fade_in=0.1)
    assert np.all(np.abs(faded) < 0.1 * np.abs(momentum))
    ctrl = DisturbanceObserverController(arm, fade_in=0.1)
    assert [ctrl.fade(t) for t in (-1.0, 0.0, 0.05, 0.1, 1.0)] == [0.0, 0.0, 0.5, 1.0, 1.0]


def test_compensation_removes_the_offset_of_a_constant_torque(arm):
    """Eq. (14) at rest under a constant torque d has the offset (I + K1 Λ1) z1 = d (closed form,
    q̂̇ = q̇ = 0 at the equilibrium); the disturbance observer and the integral remove it."""
    d = np.array([2.0, 1.0])
    hold = Sinusoid(offset=[0.3, 0.2], amplitude=0.0, frequency=0.1)
    plant = PinocchioPlant(arm, damping=0.0, friction=0.0, disturbance=d)
    q0 = arm.to_configuration(np.array([0.3, 0.2]))
    kw = dict(t_final=12.0, mode="sampled", plant=plant, q0=q0)
    obs = LinearVelocityObserver(arm, 100.0)
    paper = simulate(arm, hold, BacksteppingController(arm), obs, **kw)
    offset = np.linalg.solve(np.eye(2) + 30.0 * 2.0 * np.eye(2), d)  # z1 at the equilibrium
    np.testing.assert_allclose(paper.tracking_error[-1], offset, rtol=1e-3)
    dob = simulate(arm, hold, DisturbanceObserverController(arm, bandwidth=30.0), obs, **kw)
    integral = simulate(arm, hold, IntegralBacksteppingController(arm, Lambda_I=1.0), obs, **kw)
    assert np.max(np.abs(dob.tracking_error[-1])) < 1e-6
    assert np.max(np.abs(integral.tracking_error[-1])) < 1e-3 * np.max(np.abs(offset))


def test_a_dead_band_leaves_its_width_of_a_constant_torque_uncompensated(arm):
    """With a dead band δ < |d|, r still converges to d but the torque subtracts d − δ sign(d):
    the offset is that of eq. (14) under δ sign(d), (I + K1 Λ1) z1 = δ sign(d) (closed form)."""
    d, delta = np.array([2.0, -1.0]), np.array([0.3, 0.2])
    hold = Sinusoid(offset=[0.3, 0.2], amplitude=0.0, frequency=0.1)
    plant = PinocchioPlant(arm, damping=0.0, friction=0.0, disturbance=d)
    ctrl = DisturbanceObserverController(arm, bandwidth=30.0, deadband=delta)
    res = simulate(
        arm, hold, ctrl, LinearVelocityObserver(arm, 100.0), t_final=12.0, mode="sampled", plant=plant,
        q0=arm.to_configuration(np.array([0.3, 0.2])),
    )  # fmt: skip
    offset = np.linalg.solve(np.eye(2) + 30.0 * 2.0 * np.eye(2), delta * np.sign(d))
    np.testing.assert_allclose(res.tracking_error[-1], offset, rtol=1e-3)
    np.testing.assert_allclose(res.extra["tau_d_hat"][-1], d, rtol=1e-6)


def test_friction_compensated_ten_times_better_than_the_paper(arm):
    """Unmodelled viscous and Coulomb friction: the disturbance observer's error ≤ 0.1× eq. (14)'s."""
    plant = PinocchioPlant(arm, damping=[0.6, 0.2], friction=[1.2, 0.4], friction_velocity=0.05)
    kw = dict(t_final=2.0, mode="sampled", plant=plant)
    obs = LinearVelocityObserver(arm, 300.0)
    paper = simulate(arm, paper_case(2), BacksteppingController(arm), obs, **kw).metrics(1.0)
    dob = simulate(arm, paper_case(2), DisturbanceObserverController(arm, bandwidth=90.0), obs, **kw).metrics(1.0)
    assert dob.rms_tracking_error < 0.1 * paper.rms_tracking_error


def test_continuous_mode_carries_the_controller_state(arm):
    """Continuous mode integrates the state: with a small period the sampled run converges to it."""
    d = np.array([2.0, -1.0])
    plant = PinocchioPlant(arm, damping=0.0, friction=0.0, disturbance=d)
    ctrl = DisturbanceObserverController(arm, bandwidth=20.0)
    obs = LinearVelocityObserver(arm, 60.0)
    cont = simulate(arm, paper_case(2), ctrl, obs, t_final=1.0, plant=plant)
    errs = []
    for rate in (2000.0, 8000.0):
        samp = simulate(arm, paper_case(2), ctrl, obs, t_final=1.0, mode="sampled", rate=rate, plant=plant)
        step = int(rate / 1000)
        errs.append(np.max(np.abs(samp.q[::step][: len(cont.t)] - cont.q)))
    assert errs[1] < errs[0] / 2.5  # first order in h
    assert errs[1] < 1e-4


def test_collision_detected_and_reported(arm):
    """A 20 N·m pulse on joint 2 is detected within 10 ms (threshold 5 N·m, ω_d = 300 1/s),
    reported with its time and joint in info, and the residual is in the CSV."""
    pulse = [[0.5, 0.05, 1, 20.0]]
    ctrl = DisturbanceObserverController(arm, bandwidth=300.0, compensate=False, threshold=[5.0, 5.0], detect_after=0.3)
    res = simulate(
        arm, paper_case(2), ctrl, LinearVelocityObserver(arm, 300.0), t_final=0.7, mode="sampled",
        plant=PinocchioPlant(arm, damping=0.0, friction=0.0, pulses=pulse),
    )  # fmt: skip
    hit = res.info["controller"]["collision"]
    assert hit["detected"] and hit["joint"] == arm.joint_names[1]
    assert 0.5 <= hit["time"] <= 0.51
    assert res.csv_header()[-2:] == [f"tau_d_hat[{j}]" for j in arm.joint_names]


def test_payload_mass_at_rest():
    """A 1.5 kg mass added at the paper arm's tip: the residual at rest gives it back (2 %)."""
    model_robot = Robot.paper_arm()
    heavy = Robot.paper_arm()
    frame = heavy.model.frames[heavy.model.nframes - 1]
    joint = frame.parentJoint
    point = frame.placement.translation
    heavy.model.inertias[joint] = heavy.model.inertias[joint] + pin.Inertia(1.5, point, np.zeros((3, 3)))
    q_hold = np.array([0.4, -0.3])
    hold = Sinusoid(offset=q_hold, amplitude=0.0, frequency=0.1)
    ctrl = DisturbanceObserverController(model_robot, bandwidth=30.0)
    res = simulate(
        heavy, hold, ctrl, LinearVelocityObserver(model_robot, 100.0), t_final=6.0, mode="sampled",
        q0=heavy.to_configuration(q_hold), plant=PinocchioPlant(heavy, damping=0.0, friction=0.0),
    )  # fmt: skip
    r = res.extra["tau_d_hat"][-1]
    m = payload_mass(model_robot, frame.name, heavy.to_configuration(res.q[-1]), r, point=np.zeros(3))
    assert abs(m - 1.5) < 0.03


def test_pseudo_inertia_round_trip_and_projection(arm):
    """J of Pinocchio's 10 parameters is [[½ tr(I) 𝟙 − I, h], [hᵀ, m]] (written out here), the
    inverse recovers them, and the projection lifts a body with negative mass into J ⪰ 0."""
    p = np.stack([arm.model.inertias[i].toDynamicParameters() for i in range(1, arm.model.njoints)])
    J = pseudo_inertias(p)
    m, h = p[0, 0], p[0, 1:4]
    inertia = np.array([[p[0, 4], p[0, 5], p[0, 7]], [p[0, 5], p[0, 6], p[0, 8]], [p[0, 7], p[0, 8], p[0, 9]]])
    np.testing.assert_allclose(J[0, :3, :3], 0.5 * np.trace(inertia) * np.eye(3) - inertia, atol=1e-14)
    np.testing.assert_allclose(J[0, :3, 3], h)
    assert J[0, 3, 3] == m
    np.testing.assert_allclose(parameters_of(J), p, atol=1e-12)
    ctrl = AdaptiveBacksteppingController(arm)
    bad = ctrl.nominal.copy()
    bad[0] = -2.0  # a negative mass
    bad[-1] = -0.5  # a negative Coulomb level
    fixed = ctrl.project(bad)
    assert np.all(np.linalg.eigvalsh(pseudo_inertias(fixed[:20].reshape(2, 10)))[:, 0] >= ctrl.floor - 1e-12)
    assert fixed[-1] == 0.0
    assert np.array_equal(ctrl.project(ctrl.nominal), ctrl.nominal)  # inside: untouched


def test_adaptive_regressor_is_the_model(arm):
    """Y_a(q, q̂̇, q̇_r, a) θ = M a + C(q, q̂̇) q̇_r + G + b q̇_r + f_c tanh(q̇_r / v_s) (Pinocchio's M, C, G)."""
    rng = np.random.default_rng(3)
    ctrl = AdaptiveBacksteppingController(arm, friction_velocity=0.05)
    theta = ctrl.nominal.copy()
    theta[20:] = [0.4, 0.2, 0.3, 0.1]
    for _ in range(5):
        q, v_hat, v_r, a = rng.normal(size=(4, 2))
        M, C, G = arm.mass_matrix(q), arm.coriolis_matrix(q, v_hat), arm.gravity(q)
        expected = M @ a + C @ v_r + G + theta[20:22] * v_r + theta[22:] * np.tanh(v_r / 0.05)
        np.testing.assert_allclose(ctrl.regressor(q, v_hat, v_r, a) @ theta, expected, atol=1e-10)


def test_adaptive_with_gamma_zero_is_its_fixed_law(arm):
    """γ = 0 freezes θ̂ = the model's: the law is Slotine–Li's feed-forward with eq. (14)'s −z1,
    written out here in numpy with Pinocchio's M, C, G."""
    ctrl = AdaptiveBacksteppingController(arm, gamma=0.0)
    q, v_hat = np.array([0.2, -0.4]), np.array([0.3, 0.1])
    ref = Reference(np.array([0.25, -0.3]), np.array([0.5, 0.2]), np.array([-0.1, 0.4]))
    z1 = q - ref.q
    v_r = ref.v - 2.0 * z1
    a_r = ref.a - 2.0 * (v_hat - ref.v)
    M, C, G = arm.mass_matrix(q), arm.coriolis_matrix(q, v_hat), arm.gravity(q)
    expected = M @ a_r + C @ v_r + G - z1 - 30.0 * (v_hat - v_r)
    np.testing.assert_allclose(ctrl.torque(0.0, q, v_hat, ref), expected, atol=1e-10)


def test_friction_feedforward_part_is_friction_compensated(arm):
    """The registered part is FrictionCompensated(eq. 14, FrictionModel): the same torque to the bit."""
    part = CONTROLLERS.build(
        "friction_feedforward", arm, {"damping": [0.1, 0.2], "friction": 0.3, "friction_velocity": 0.05},
        gain=lambda n, v, m: v,
    )  # fmt: skip
    ref = FrictionCompensated(BacksteppingController(arm), FrictionModel((0.1, 0.2), (0.3, 0.3), 0.05))
    q, v = np.array([0.1, 0.2]), np.array([0.3, -0.2])
    r = Reference(np.array([0.0, 0.1]), np.array([0.4, -0.5]), np.array([0.1, 0.2]))
    assert np.array_equal(part.torque(0.0, q, v, r), ref.torque(0.0, q, v, r))
    model_values = BacksteppingFrictionFeedforward(arm)  # "model": the URDF's (zero here)
    assert model_values.friction.is_zero


def test_torque_pulses_and_their_file_form(arm):
    pulses = TorquePulses.from_rows([[1.0, 0.05, 1, 10.0]], 2, arm.joint_names)
    assert np.array_equal(pulses(1.02), [0.0, 10.0]) and np.array_equal(pulses(1.05), [0.0, 0.0])
    plant = PLANTS.build("pinocchio", arm, {"pulses": [[1.0, 0.05, 1, 10.0]], "disturbance": [1.0, 0.0]}, gain=None)
    assert np.array_equal(plant.tau_ext(1.01), [1.0, 10.0]) and plant.native_form() is None
    with pytest.raises(ConfigError, match=r"joint must be an index 0 … 1 \(0: joint1"):
        TorquePulses.from_rows([[1.0, 0.05, 2, 10.0]], 2, ("joint1", "joint2"))
    with pytest.raises(ConfigError, match="duration > 0"):
        TorquePulses.from_rows([[1.0, 0.0, 0, 10.0]], 2)
    with pytest.raises(ConfigError, match="list of rows"):
        PLANTS.build("pinocchio", arm, {"pulses": [1.0, 0.05, 1, 10.0]}, gain=None)


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda a: DisturbanceObserverController(a, bandwidth=-1.0), "bandwidth must be > 0"),
        (lambda a: DisturbanceObserverController(a, threshold=[1.0, 2.0, 3.0]), r"threshold must have shape \(2,\)"),
        (lambda a: DisturbanceObserverController(a, bandwidth=2000.0).start(1e-3), "bandwidth × period = 2 > 1"),
        (lambda a: DisturbanceObserverController(a, fade_in=-0.1), "fade_in"),
        (lambda a: IntegralBacksteppingController(a, limits="max"), "limits must be 'urdf'"),
        (lambda a: IntegralBacksteppingController(a, limits=[1.0, -1.0]), "must be > 0"),
        (lambda a: AdaptiveBacksteppingController(a, gamma=-1.0), "gamma must be a finite number ≥ 0"),
        (lambda a: AdaptiveBacksteppingController(a, friction_velocity=0.0), "friction_velocity must be > 0"),
        (lambda a: AdaptiveBacksteppingController(a, leakage=-1.0), "leakage must be a finite number ≥ 0"),
        (lambda a: BacksteppingFrictionFeedforward(a, damping="urdf"), "'model'"),
    ],
)
def test_bad_parameters_refused(arm, build, match):
    with pytest.raises(ArmtrackError, match=match):
        build(arm)


def test_compare_knows_the_compensating_schemes():
    from armtrack.compare.schemes import COMPENSATING, SCHEMES, resolve_schemes

    assert [s.name for s in resolve_schemes(None)] == list(SCHEMES)  # the default is unchanged
    group = [s.name for s in resolve_schemes(["compensation"])]
    assert group == ["paper", *COMPENSATING]
    assert [s.name for s in resolve_schemes(["disturbance_observer"])] == ["disturbance_observer"]


def _panda_detection_run(reference: str, t_final: float, pulses=None, **kw):
    """The compare Panda (its gains), the linear observer at L_d = 100, the residual at
    ω_d = 100 1/s without compensation, 14-bit encoders, 1 kHz, the rigid-body plant."""
    from armtrack.compare.robots import CASES
    from armtrack.parts.sensors.encoder import Encoder

    case = CASES["panda"]()
    robot = case.robot
    traj, q0, _, _ = case.reference(reference)
    ctrl = DisturbanceObserverController(robot, case.Lambda1, case.K1, bandwidth=100.0, compensate=False, **kw)
    return simulate(
        robot, traj, ctrl, LinearVelocityObserver(robot, 100.0), t_final=t_final, mode="sampled",
        q0=robot.to_configuration(q0), sensor=Encoder.bits(14),
        plant=PinocchioPlant(robot, damping=0.0, friction=0.0, pulses=pulses),
    )  # fmt: skip


def test_collision_on_the_panda_within_10_ms_and_no_false_alarm():
    """The issue's goal, 14-bit encoders: Σ and the threshold (twice the largest rᵀ Σ⁻¹ r) come
    from 60 s of normal tracking on the *tuning* reference; on the evaluation reference, 60 s of
    normal tracking raise no alarm, and a 10 N·m, 50 ms pulse on joint 4 or on joint 6 is
    detected within 10 ms and isolated to its joint. Per joint, joint 4's residual cannot: its
    noise peak (r ∝ M̂ L_d ω_d times the encoder's error, M̂₄₄ ≈ 1 kg·m²) exceeds what the pulse
    builds in 10 ms."""
    from armtrack.parts.controllers.disturbance_observer import noise_covariance

    calibration = _panda_detection_run("tuning", 60.0)
    sigma = noise_covariance(calibration, after=1.0)
    r = calibration.extra["tau_d_hat"][calibration.t >= 1.0]
    threshold = 2.0 * float(np.max(np.einsum("ki,ij,kj->k", r, np.linalg.inv(sigma), r)))
    watch = dict(noise_covariance=sigma, threshold=threshold, detect_after=1.0)
    normal = _panda_detection_run("evaluation", 60.0, **watch)
    assert normal.info["controller"]["collision"]["detected"] is False
    for joint in (3, 5):
        res = _panda_detection_run("evaluation", 5.1, [[5.0, 0.05, joint, 10.0]], **watch)
        hit = res.info["controller"]["collision"]
        assert hit["detected"] and hit["joint"] == f"panda_joint{joint + 1}"
        assert 5.0 <= hit["time"] <= 5.010
    noise_peak = np.abs(normal.extra["tau_d_hat"][normal.t >= 1.0, 3]).max()
    pulse = _panda_detection_run("evaluation", 5.1, [[5.0, 0.05, 3, 10.0]])
    assert pulse.extra["tau_d_hat"][5010, 3] < noise_peak  # per joint, joint 4 is not seen in 10 ms


def test_whitened_detection_refuses_what_it_cannot_use(arm):
    from armtrack.parts.controllers.disturbance_observer import noise_covariance

    with pytest.raises(ConfigError, match="threshold is one number"):
        DisturbanceObserverController(arm, noise_covariance=np.eye(2), threshold=[1.0, 2.0])
    with pytest.raises(ConfigError, match="symmetric positive definite"):
        DisturbanceObserverController(arm, noise_covariance=[[1.0, 2.0], [2.0, 1.0]], threshold=3.0)
    with pytest.raises(ConfigError, match=r"\(2, 2\) matrix"):
        DisturbanceObserverController(arm, noise_covariance=np.eye(3), threshold=3.0)
    plain = simulate(arm, paper_case(2), BacksteppingController(arm), LinearVelocityObserver(arm), t_final=0.1)
    with pytest.raises(ConfigError, match="no disturbance-observer residual"):
        noise_covariance(plain)


def test_adaptive_parameters_converge_under_persistent_excitation(arm):
    """Continuous time, the linear observer, a model 30 % too heavy and a reference of three
    harmonics per joint (a Fourier series, persistently exciting): θ̂ converges on what the
    motion identifies, the torque it predicts along the reference. The RMS of Y θ̃ over one
    period of the reference (θ̃ = θ̂ − θ, θ the plant's parameters, Y the controller's own
    regressor at (q_d, q̇_d, q̇_d, q̈_d)) falls at least 5× from θ̂(0) to θ̂(20 s), and the
    tracking error with it. (The standard parameters themselves are not all identifiable, so
    θ̃ itself need not vanish.)"""
    model = arm.with_scaled_inertia(1.3)
    ctrl = AdaptiveBacksteppingController(model, gamma=2.0, friction=False)
    truth = AdaptiveBacksteppingController(arm, friction=False).nominal
    # three harmonics of 0.2 Hz per joint, from rest at (0.2, −0.3) rad (Σ l a_l = Σ l² b_l = 0)
    a = [[0.6, -0.15, -0.1], [0.45, 0.0, -0.15]]
    b = [[0.4, -0.1, 0.0], [-0.18, 0.0, 0.02]]
    ref = FourierSeries(start=[0.2, -0.3], a=a, b=b, base_frequency=0.2, periods=4)
    q0 = arm.to_configuration(np.array([0.2, -0.3]))
    res = simulate(arm, ref, ctrl, LinearVelocityObserver(model, 60.0), t_final=20.0, q0=q0, rtol=1e-6, atol=1e-6)
    theta_end = np.asarray(res.info["controller"]["parameters_end"])
    q_d, v_d, a_d = ref.evaluate_many(np.linspace(0.0, 5.0, 251))

    def torque_error(theta: np.ndarray) -> float:
        e = [
            ctrl.regressor(arm.to_configuration(q), v, v, acc) @ (theta - truth)
            for q, v, acc in zip(q_d, v_d, a_d, strict=True)
        ]
        return float(np.sqrt(np.mean(np.square(e))))

    start, end = torque_error(ctrl.nominal), torque_error(theta_end)
    assert end < start / 5, (start, end)
    err = np.linalg.norm(res.tracking_error, axis=1)
    first, last = (np.sqrt(np.mean(err[(res.t >= lo) & (res.t < hi)] ** 2)) for lo, hi in ((1.0, 6.0), (15.0, 20.0)))
    assert last < first / 2, (first, last)


def test_leakage_stops_the_adaptive_drift_of_a_sampled_loop(arm):
    """Exact model, 1 kHz, L_d = 1000, Case 2: the gradient law alone drifts (the hold's lag and
    the observer's error correlate with the regressor) to over 10× eq. (14)'s error; with the
    σ-modification (σ = 10 1/s) it stays within 1.1× of it, and θ̂ ends nearer the true θ⁰."""
    kw = dict(t_final=5.0, mode="sampled")
    obs = LinearVelocityObserver(arm, 1000.0)
    paper = simulate(arm, paper_case(2), BacksteppingController(arm), obs, **kw).metrics(2.5).rms_tracking_error
    runs = {}
    for sigma in (0.0, 10.0):
        ctrl = AdaptiveBacksteppingController(arm, leakage=sigma)
        res = simulate(arm, paper_case(2), ctrl, obs, **kw)
        theta = np.asarray(res.info["controller"]["parameters_end"])
        runs[sigma] = (res.metrics(2.5).rms_tracking_error, np.linalg.norm(theta - ctrl.nominal))
    assert runs[0.0][0] > 10.0 * paper
    assert runs[10.0][0] < 1.1 * paper
    assert runs[10.0][1] < runs[0.0][1]
