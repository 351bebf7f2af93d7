"""The compiled forms of the other controllers and observers against their Python forms.

Slotine–Li, computed torque, PD + gravity and a torque-limited backstepping law; the
compensating controllers (friction feed-forward on q̇_d around eq. 14 and around Slotine–Li,
integral backstepping with conditional integration at the actuator's limits, adaptive
backstepping with its projection; the last two with a state of their own, so sampled and batch
runs only, their reports compared too); the Kalman,
backward-difference, high-gain, true-velocity and model-based observers (tests/test_native.py
covers eq. 14 with the linear observer and the dirty derivative). Each scheme runs the same
call twice, compiled (the default when the extension is built) and with the compiled path
disabled, on the paper arm and the Panda, with and without the plant, sensor and actuator
stages; in the sampled loop, a batch and the online Tracker, and in continuous time where the
observer has a continuous form. The Python path is the reference (the rest of the suite checks
it against closed forms and independent code). Sampled runs agree to 1e-12 rad; continuous runs
within a small multiple of the adaptive solver's own round-off spread (the Python path moved by
1e-15 rad at the start), as in tests/test_native.py.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest

from armtrack import BacksteppingController, LinearVelocityObserver, Robot, simulate
from armtrack.models.friction import FrictionModel
from armtrack.online import Tracker
from armtrack.parts.actuators import Actuator
from armtrack.parts.controllers import (
    ComputedTorqueController,
    Controller,
    FrictionCompensated,
    PDGravityController,
    SlotineLiController,
    TorqueLimited,
)
from armtrack.parts.controllers.adaptive import AdaptiveBacksteppingController
from armtrack.parts.controllers.feedforward import BacksteppingFrictionFeedforward
from armtrack.parts.controllers.integral import IntegralBacksteppingController
from armtrack.parts.observers import (
    BackwardDifferenceObserver,
    DirtyDerivativeObserver,
    HighGainObserver,
    KalmanVelocityObserver,
    ModelBasedObserver,
    Observer,
    TrueVelocity,
)
from armtrack.parts.observers.kalman import encoder_variance
from armtrack.parts.plants import PinocchioPlant
from armtrack.parts.sensors import Encoder
from armtrack.simulation import native, simulate_batch
from armtrack.trajectories import Sinusoid, Trajectory, paper_case

pytestmark = pytest.mark.skipif(
    native.module() is None, reason=f"compiled sample period not available: {native.unavailable_reason()}"
)

TOL_Q = 1e-12  # rad
RATE = 1000.0


@dataclass
class Arm:
    """A robot with gains stable at 1 kHz, a reference, a start and its stages."""

    robot: Robot
    traj: Trajectory
    q0: np.ndarray
    K1: np.ndarray | float
    limits: np.ndarray
    plant: PinocchioPlant
    sensor: Encoder
    actuator: Actuator
    t_final: float  # s, without stages (with stages: t_final_stages)
    t_final_stages: float


@pytest.fixture(scope="module")
def paper() -> Arm:
    robot = Robot.paper_arm()
    plant = PinocchioPlant(
        robot, damping=0.1, friction=0.3, friction_velocity=0.05, armature=[0.02, 0.01], disturbance=[0.5, -0.2]
    )
    return Arm(
        robot, paper_case(2), np.array([0.3, -0.2]), 30.0, np.array([60.0, 20.0]), plant,
        Encoder.bits(12, noise_std=1e-4, seed=3, delay=1), Actuator(limits=[40.0, 8.0], rate_limit=2000.0, delay=1),
        5.0, 5.0,
    )  # fmt: skip


@pytest.fixture(scope="module")
def panda() -> Arm:
    robot = Robot.from_example("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])
    q_ref = robot.reference_configuration()
    theta = robot.to_coordinates(q_ref)
    traj = Sinusoid(offset=theta, amplitude=0.2, frequency=np.linspace(0.2, 0.5, robot.nv))
    plant = PinocchioPlant(robot, damping=0.05, friction=0.1, friction_velocity=0.05, armature=0.1)
    return Arm(
        robot, traj, theta + 0.05, 30.0 * np.diag(robot.mass_matrix(q_ref)), robot.effort_limits, plant,
        Encoder.bits(14, noise_std=1e-4, seed=1, delay=1), Actuator(limits="urdf", rate_limit=5e4, delay=1),
        2.0, 1.0,
    )  # fmt: skip


def _backstepping(a: Arm) -> BacksteppingController:
    return BacksteppingController(a.robot, 2.0, a.K1)


#: scheme name → (controller, observer) on an arm, the gains a comparison uses at ω = 30 rad/s
SCHEMES: dict[str, Callable[[Arm], tuple[Controller, Observer]]] = {
    "slotine_li": lambda a: (SlotineLiController(a.robot, 2.0, a.K1), LinearVelocityObserver(a.robot, 30.0)),
    "slotine_li_exact_rule": lambda a: (
        SlotineLiController(a.robot, 2.0, a.K1),
        LinearVelocityObserver(a.robot, 30.0, discretization="exact"),
    ),
    "computed_torque": lambda a: (
        ComputedTorqueController(a.robot, 60.0, 32.0),
        DirtyDerivativeObserver(a.robot, 30.0),
    ),
    "pd_gravity": lambda a: (
        PDGravityController(a.robot, 2.0 * np.asarray(a.K1), a.K1),
        DirtyDerivativeObserver(a.robot, 30.0),
    ),
    "kalman": lambda a: (
        _backstepping(a),
        KalmanVelocityObserver.with_bandwidth(a.robot, RATE, 300.0, encoder_variance(2 * np.pi / 2**14, 1e-4)),
    ),
    "backward_difference": lambda a: (_backstepping(a), BackwardDifferenceObserver(a.robot, RATE)),
    "high_gain": lambda a: (TorqueLimited(_backstepping(a), a.limits), HighGainObserver(a.robot, 1 / 30)),
    "true_velocity": lambda a: (_backstepping(a), TrueVelocity(a.robot)),
    "model_based": lambda a: (_backstepping(a), ModelBasedObserver(a.robot, 60.0, 900.0)),
    "friction_feedforward": lambda a: (
        BacksteppingFrictionFeedforward(a.robot, 2.0, a.K1, damping=0.1, friction=0.3, friction_velocity=0.05),
        LinearVelocityObserver(a.robot, 30.0),
    ),
    "friction_feedforward_slotine_li": lambda a: (
        FrictionCompensated(SlotineLiController(a.robot, 2.0, a.K1), _friction(a, 0.05, 0.2, 0.02)),
        LinearVelocityObserver(a.robot, 30.0, discretization="exact"),
    ),
    # anti-windup at the actuator's limits (the stages' are lower on the paper arm's second joint)
    "integral": lambda a: (
        IntegralBacksteppingController(a.robot, 2.0, a.K1, Lambda_I=2.0, limits=a.actuator.torque_limits(a.robot)),
        LinearVelocityObserver(a.robot, 30.0),
    ),
    "adaptive": lambda a: (
        AdaptiveBacksteppingController(a.robot, 2.0, a.K1, gamma=2.0),
        LinearVelocityObserver(a.robot, 30.0),
    ),
}
#: the schemes whose controller has a state of its own (no continuous or online compiled form)
STATEFUL = ("integral", "adaptive")
#: the schemes whose observer has a continuous-time form
CONTINUOUS = [s for s in SCHEMES if s not in ("kalman", "backward_difference", "slotine_li_exact_rule", *STATEFUL)]


def _friction(a: Arm, b: float, f_c: float, v_s: float) -> FrictionModel:
    return FrictionModel((b,) * a.robot.nv, (f_c,) * a.robot.nv, v_s)


def both(fn):
    """``fn()`` on the compiled path and on the Python path."""
    got = fn()
    with native.disabled():
        want = fn()
    return got, want


def assert_close(got, want, spread: dict[str, float] | None = None) -> None:
    """q, q̂ to 1e-12 rad, q̇, q̂̇, τ to 1e-10 of their size; or, with ``spread`` (each series'
    own round-off spread on the Python path), within 20 times that where it is larger."""
    np.testing.assert_array_equal(got.t, want.t)
    for key in ("q", "q_hat", "v", "v_hat", "tau"):
        a, b = getattr(got, key), getattr(want, key)
        base = TOL_Q if key in ("q", "q_hat") else 1e-10 * max(1.0, float(np.abs(b).max()))
        tol = max(base, 20 * (spread or {}).get(key, 0.0))
        err = float(np.abs(a - b).max())
        assert err <= tol, f"{key}: max difference {err:.3g} > {tol:.3g}"


def _sampled(a: Arm, scheme: str, stages: bool, **kw):
    ctrl, obs = SCHEMES[scheme](a)
    if stages:
        kw.update(plant=a.plant, sensor=a.sensor, actuator=a.actuator, substeps=4)
    t_final = a.t_final_stages if stages else a.t_final
    return simulate(
        a.robot, a.traj, ctrl, obs, mode="sampled", rate=RATE, t_final=t_final, q0=a.q0, check_stability=False, **kw
    )


@pytest.mark.parametrize("stages", [False, True], ids=["ideal", "stages"])
@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("arm", ["paper", "panda"])
def test_sampled_run_equals_the_python_parts(arm: str, scheme: str, stages: bool, request) -> None:
    a = request.getfixturevalue(arm)
    got, want = both(lambda: _sampled(a, scheme, stages))
    assert got.info["sample_period"]["implementation"] == "compiled"
    assert want.info["sample_period"]["implementation"] == "python"
    assert_close(got, want)
    if stages:
        assert got.info["actuator"]["samples"] == want.info["actuator"]["samples"] == len(want.t)
        for key in ("saturated_fraction", "rate_limited_fraction"):
            assert got.info["actuator"][key] == want.info["actuator"][key], key
        assert got.info["sensor"]["max_quantisation_noise_error"] == pytest.approx(
            want.info["sensor"]["max_quantisation_noise_error"], rel=1e-12
        )


@pytest.mark.parametrize("arm", ["paper", "panda"])
def test_batch_of_per_run_laws_equals_the_python_batch(arm: str, request) -> None:
    """One batch with a different law, observer and gain in every run, with all stages."""
    a = request.getfixturevalue(arm)
    names = list(SCHEMES)
    pairs = [SCHEMES[n](a) for n in names]
    rng = np.random.default_rng(4)
    q0s = a.q0 + rng.uniform(-0.02, 0.02, (len(pairs), a.robot.nv))
    got, want = both(
        lambda: simulate_batch(
            a.robot, a.traj, q0s=q0s, controllers=[c for c, _ in pairs], observers=[o for _, o in pairs],
            t_final=a.t_final_stages, plant=a.plant, sensor=a.sensor, actuator=a.actuator, substeps=4,
        )
    )  # fmt: skip
    assert got.info["sample_period"]["implementation"] == "compiled"
    assert want.info["sample_period"]["implementation"] == "python"
    np.testing.assert_array_equal(got.n_samples, want.n_samples)
    for key in ("q", "q_hat"):
        err = float(np.nanmax(np.abs(getattr(got, key) - getattr(want, key))))
        assert err <= TOL_Q, f"{key}: {err:.3g} rad"
    for key in ("v", "v_hat", "tau"):
        b = getattr(want, key)
        assert float(np.nanmax(np.abs(getattr(got, key) - b))) <= 1e-10 * max(1.0, float(np.nanmax(np.abs(b)))), key


def _track(a: Arm, scheme: str, skip: set[int]):
    """The Tracker driven by the stages' plant stepped by hand at 1 kHz, samples in ``skip`` missed."""
    ctrl, obs = SCHEMES[scheme](a)
    tracker = Tracker(a.robot, a.traj, ctrl, obs, rate=RATE, duration=1.0)
    h, run = 1.0 / RATE, a.plant.start(1.0 / RATE, 4)
    q, v = a.robot.to_configuration(a.q0), np.zeros(a.robot.nv)
    tracker.start(0.0, q)
    tau = np.zeros(a.robot.nv)
    for k in range(1000):
        if k not in skip:
            tau = tracker.step(k * h, q).copy()
        q, v, _ = run.step(k * h, q, v, tau)
    return tracker


@pytest.mark.parametrize("scheme", [s for s in SCHEMES if s not in ("true_velocity", *STATEFUL)])
@pytest.mark.parametrize("arm", ["paper", "panda"])
def test_online_step_equals_the_python_step(arm: str, scheme: str, request) -> None:
    """The compiled Tracker step, missed samples included (the observer advances over the gap)."""
    a = request.getfixturevalue(arm)
    skip = {100, 101, 102, 500, 777}
    got, want = both(lambda: _track(a, scheme, skip))
    assert got.step_info["implementation"] == "compiled"
    assert want.step_info["implementation"] == "python"
    assert got.skipped == want.skipped == len(skip)
    r1, r2 = got.result(), want.result()
    for key in ("q", "q_hat"):
        err = float(np.abs(getattr(r1, key) - getattr(r2, key)).max())
        assert err <= TOL_Q, f"{key}: {err:.3g} rad"
    for key in ("v_hat", "tau"):
        b = getattr(r2, key)
        assert float(np.abs(getattr(r1, key) - b).max()) <= 1e-10 * max(1.0, float(np.abs(b).max())), key


def test_true_velocity_has_no_online_step(paper: Arm) -> None:
    step, info = native.online_step(
        _backstepping(paper), TrueVelocity(paper.robot), 1e-3, np.zeros((3, 2)), np.zeros((3, 2)), np.zeros((3, 2))
    )
    assert step is None
    assert "needs the plant's velocity" in info["reason"]


def _continuous(a: Arm, scheme: str, q0: np.ndarray, limits: bool):
    ctrl, obs = SCHEMES[scheme](a)
    kw = {"plant": a.plant, "actuator": Actuator(limits=a.limits)} if limits else {}
    return simulate(
        a.robot, a.traj, ctrl, obs, mode="continuous", rtol=1e-9, atol=1e-9, output_dt=1e-3, t_final=2.0, q0=q0, **kw
    )


@pytest.mark.parametrize("stages", [False, True], ids=["ideal", "friction_and_limits"])
@pytest.mark.parametrize("scheme", CONTINUOUS)
def test_continuous_rhs_within_the_solvers_own_round_off_spread(paper: Arm, scheme: str, stages: bool) -> None:
    """The adaptive solver's step decisions amplify round-off (more with friction, saturation
    and the high-gain observer's peaking): the compiled right-hand side must stay within 20
    times the Python path's own spread when q(0) moves by 1e-15 rad."""
    got = _continuous(paper, scheme, paper.q0, stages)
    with native.disabled():
        want = _continuous(paper, scheme, paper.q0, stages)
        nudged = _continuous(paper, scheme, paper.q0 + np.r_[1e-15, 0.0], stages)
    assert got.info["rhs"]["implementation"] == "compiled"
    assert want.info["rhs"]["implementation"] == "python"
    spread = {
        k: float(np.abs(getattr(nudged, k) - getattr(want, k)).max()) for k in ("q", "q_hat", "v", "v_hat", "tau")
    }
    # a round-off spread, not another trajectory (the high-gain observer's peaking through the
    # torque limits makes its spread the largest: 4.3e-6 rad on the paper arm)
    assert spread["q"] < 1e-5
    assert_close(got, want, spread)


@pytest.mark.parametrize("scheme", STATEFUL)
@pytest.mark.parametrize("arm", ["paper", "panda"])
def test_a_compensating_controllers_state_and_report_equal_the_python_run(arm: str, scheme: str, request) -> None:
    """With every stage: the integral ξ and the share of periods a joint was held, the adapted
    parameters θ̂ at the end, as the Python run reports them (ξ to 1e-12 rad·s, θ̂ to 1e-9 of its
    size); the anti-windup did hold a joint on the paper arm, whose second joint saturates."""
    a = request.getfixturevalue(arm)
    got, want = both(lambda: _sampled(a, scheme, True))
    assert got.info["sample_period"]["implementation"] == "compiled"
    rep, ref = got.info["controller"], want.info["controller"]
    assert set(rep) == set(ref)
    if scheme == "integral":
        assert rep["frozen_fraction"] == ref["frozen_fraction"]
        assert float(np.abs(np.subtract(rep["integral"], ref["integral"])).max()) <= TOL_Q
        if arm == "paper":
            assert ref["frozen_fraction"] > 0.0
    else:
        np.testing.assert_array_equal(rep["parameters_start"], ref["parameters_start"])
        end, end_ref = np.array(rep["parameters_end"]), np.array(ref["parameters_end"])
        assert float(np.abs(end - end_ref).max()) <= 1e-9 * max(1.0, float(np.abs(end_ref).max()))
        assert not np.array_equal(end_ref, ref["parameters_start"])  # the parameters did adapt


def test_the_adaptive_projection_acts_in_the_compared_run(paper: Arm, monkeypatch) -> None:
    """The Python reference of the adaptive scheme (ideal loop, paper arm) projects its
    parameters: a body's pseudo-inertia eigenvalue is raised and a friction value clipped at 0 in
    many periods, so the compiled projection is exercised by the equality above."""
    from armtrack.parts.controllers.adaptive import pseudo_inertias

    counts = {"inertia": 0, "friction": 0}
    project = AdaptiveBacksteppingController.project

    def counting(self, theta):
        n = 10 * self.nb
        counts["inertia"] += int(
            np.any(np.linalg.eigvalsh(pseudo_inertias(theta[:n].reshape(self.nb, 10)))[:, 0] < self.floor)
        )
        counts["friction"] += int(np.any(theta[n:] < 0))
        return project(self, theta)

    monkeypatch.setattr(AdaptiveBacksteppingController, "project", counting)
    got, want = both(lambda: _sampled(paper, "adaptive", False))
    assert counts["inertia"] > 100 and counts["friction"] > 10, counts
    assert got.info["sample_period"]["implementation"] == "compiled"
    assert_close(got, want)


@pytest.mark.parametrize("name", ["friction_feedforward", "integral_backstepping", "adaptive_backstepping"])
def test_track_says_the_compensating_controller_took_the_compiled_path(name: str, tmp_path, capsys) -> None:
    from armtrack.cli import main

    args = ["-v", "track", "--robot", "paper_arm", "--trajectory", "paper2", "--mode", "sampled", "--t-final", "0.2"]
    assert main([*args, "--controller", name, "--out", str(tmp_path / name)]) == 0
    debug = [line for line in capsys.readouterr().err.splitlines() if line.startswith("debug: sample period: ")]
    assert len(debug) == 1 and debug[0].startswith("debug: sample period: compiled ("), debug


@pytest.mark.parametrize(
    "controller",
    [
        {"type": "friction_feedforward", "damping": 0.05, "friction": 0.2},
        {"type": "integral_backstepping", "Lambda_I": 1.0, "limits": "urdf"},
        {"type": "adaptive_backstepping", "gamma": 0.5},
    ],
    ids=lambda c: c["type"],
)
def test_compensating_forms_on_continuous_joints(controller: dict) -> None:
    """The Kinova's continuous joints (nq = 9 > nv = 6): z1 = q_d ⊖ q and the regressor on the
    configuration, the compiled forms as the Python ones to 1e-12 rad."""
    from armtrack.experiment import experiment_from_dict

    exp = experiment_from_dict({
        "robot": {"example": "kinova"},
        "trajectory": {"family": "sinusoid", "amplitude": 0.2, "frequency": 0.5},
        "controller": {**controller, "Lambda1": 2.0, "K1": "mdiag:10"},
        "observer": {"type": "linear", "L_d": 30.0},
        "initial_state": {"q0": "offset:0.05"},
        "simulation": {"mode": "sampled", "rate": 1000.0, "t_final": 0.5},
    })  # fmt: skip
    assert exp.robot.nq > exp.robot.nv
    got, want = both(exp.simulate)
    assert got.info["sample_period"]["implementation"] == "compiled"
    assert_close(got, want)
