"""The online step API: driven by armtrack's own plant it is `simulate` in sampled mode,
sample for sample; its clock checks and its record."""

from __future__ import annotations

import contextlib

import numpy as np
import pytest

from armtrack import BacksteppingController, LinearVelocityObserver, Robot, simulate
from armtrack.errors import ConfigError, NonFiniteError, ShapeError
from armtrack.online import Tracker
from armtrack.parts.plants import PinocchioPlant
from armtrack.simulation import native
from armtrack.trajectories import Sinusoid

RATE = 1000.0


@pytest.fixture(scope="module")
def panda() -> Robot:
    return Robot.from_example("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])


def _setup(robot: Robot, discretization: str = "euler"):
    q_ref0 = robot.to_coordinates(robot.reference_configuration())
    traj = Sinusoid(offset=q_ref0, amplitude=0.1, frequency=0.5)
    M0 = np.diag(robot.mass_matrix(robot.to_configuration(q_ref0)))
    ctrl = BacksteppingController(robot, Lambda1=2.0, K1=30.0 * M0)
    obs = LinearVelocityObserver(robot, L_d=30.0, discretization=discretization)
    return traj, ctrl, obs, robot.to_configuration(q_ref0 + 0.03)


def _drive(robot, traj, ctrl, obs, q0, t_final, t0=0.0):
    """The tracker in a loop with armtrack's plant (PinocchioPlant.ideal, simulate's default: RK4 of ABA over
    each period, τ held), its clock starting at t0."""
    tracker = Tracker(robot, traj, ctrl, obs, RATE, duration=t_final)
    h = 1.0 / RATE
    plant = PinocchioPlant.ideal(robot).start(h)
    q, v = q0.copy(), np.zeros(robot.nv)
    tracker.start(t0, q)
    for k in range(round(t_final * RATE) + 1):
        tau = tracker.step(t0 + k * h, q, v)
        q, v, _ = plant.step(k * h, q, v, tau)
    return tracker


@pytest.mark.parametrize("discretization", ["euler", "exact"])
def test_tracker_equals_simulate_sample_for_sample(panda, discretization):
    traj, ctrl, obs, q0 = _setup(panda, discretization)
    t_final = 1.0
    ref = simulate(panda, traj, ctrl, obs, t_final=t_final, mode="sampled", rate=RATE, q0=q0, check_stability=False)
    got = _drive(panda, traj, ctrl, obs, q0, t_final, t0=12.5).result()
    assert got.t.shape == ref.t.shape == (1001,)
    np.testing.assert_allclose(got.t, ref.t, atol=1e-12)
    for name in ("q", "v", "q_hat", "v_hat", "q_ref", "v_ref", "a_ref"):
        np.testing.assert_allclose(getattr(got, name), getattr(ref, name), rtol=0, atol=1e-10, err_msg=name)
    # torques are O(10) N·m: compare relative to their size
    np.testing.assert_allclose(got.tau, ref.tau, rtol=0, atol=1e-9)
    assert np.linalg.norm(got.tracking_error[0]) > 0.05  # the loop really starts off the reference


def test_record_and_latency(panda):
    traj, ctrl, obs, q0 = _setup(panda)
    tracker = _drive(panda, traj, ctrl, obs, q0, 0.1)
    res = tracker.result({"driver": "test"})
    assert res.info["driver"] == "test" and res.info["mode"] == "online"
    assert res.info["skipped_samples"] == 0
    lat = tracker.latency
    assert lat.shape == (101,) and np.all(lat > 0)
    stats = tracker.latency_stats()
    assert stats["samples"] == 101 and stats["p50_us"] <= stats["p99_us"] <= stats["max_us"]
    assert tracker.error_norm == pytest.approx(np.linalg.norm(res.tracking_error[-1]), rel=1e-12)


@pytest.mark.parametrize("path", ["compiled", "python"])
def test_skipped_samples_advance_the_observer_over_the_gap(panda, path):
    """Without a sample at t = h the Euler observer (15) takes two steps with q(0) held:
    q̂₁ = q̂₀ + h (q̇_d(0) + L_d (q₀ − q̂₀)),  q̂₂ = q̂₁ + h (q̇_d(h) + L_d (q₀ − q̂₁))."""
    if path == "compiled" and native.module() is None:
        pytest.skip("compiled sample period not built")
    traj, ctrl, obs, q0 = _setup(panda)
    with contextlib.ExitStack() as stack:
        if path == "python":
            stack.enter_context(native.disabled())
        tracker = Tracker(panda, traj, ctrl, obs, RATE, duration=1.0)
    assert tracker.step_info["implementation"] == path
    q_hat0 = q0 - 0.01  # the observer starts off: the L_d term is not zero
    tracker.start(0.0, q0, q_hat0=q_hat0)
    tracker.step(0.0, q0)
    tracker.step(2e-3, q0)
    assert tracker.skipped == 1
    h, L = 1e-3, 30.0
    w = 2 * np.pi * 0.5
    vd0, vd1 = 0.1 * w * np.cos(0.0), 0.1 * w * np.cos(w * h)  # the Sinusoid's q̇_d
    q_hat1 = q_hat0 + h * (vd0 + L * (q0 - q_hat0))
    q_hat2 = q_hat1 + h * (vd1 + L * (q0 - q_hat1))
    res = tracker.result()
    np.testing.assert_allclose(res.q_hat[1], q_hat2, atol=1e-14)
    np.testing.assert_allclose(res.v_hat[1], 0.1 * w * np.cos(2 * w * h) + L * (q0 - q_hat2), atol=1e-12)
    np.testing.assert_array_equal(res.t, [0.0, 2e-3])


def test_clock_errors(panda):
    traj, ctrl, obs, q0 = _setup(panda)
    tracker = Tracker(panda, traj, ctrl, obs, RATE, duration=0.01)
    with pytest.raises(ConfigError, match=r"before Tracker.start"):
        tracker.step(0.0, q0)
    tracker.start(1.0, q0)
    with pytest.raises(ConfigError, match=r"not on the grid"):
        tracker.step(1.0005, q0)
    tracker.step(1.0, q0)
    with pytest.raises(ConfigError, match=r"sample 0 was already taken"):
        tracker.step(1.0, q0)
    with pytest.raises(ConfigError, match=r"past the buffer's end"):
        tracker.step(1.02, q0)
    with pytest.raises(ShapeError, match=r"q must have shape \(7,\)"):
        tracker.step(1.001, q0[:3])
    with pytest.raises(ConfigError, match=r"rate must be a positive"):
        Tracker(panda, traj, ctrl, obs, -1.0)


@pytest.mark.parametrize(
    ("t", "v", "error", "match"),
    [
        (float("nan"), None, NonFiniteError, r"t = nan is not a finite time in s"),
        (float("inf"), None, NonFiniteError, r"t = inf is not a finite time in s"),
        (-float("inf"), None, NonFiniteError, r"t = -inf is not a finite time in s"),
        ("1.001", None, ShapeError, r"t must be a time in s \(one number\), got str '1.001'"),
        (0.999, None, ConfigError, r"t = 0.999 s is 0.001 s before t0 = 1 s, where the reference starts"),
        (0.5, None, ConfigError, r"t = 0.5 s is 0.5 s before t0 = 1 s"),
        (1.001, np.zeros(3), ShapeError, r"v \(the driver's velocity, for the record\) must have shape \(7,\), got \(3,\)"),  # noqa: E501
        (1.001, np.zeros((7, 1)), ShapeError, r"must have shape \(7,\), got \(7, 1\)"),
    ],
)  # fmt: skip
def test_hostile_step_arguments_are_refused_and_the_record_kept(panda, t, v, error, match):
    """A time that is NaN, infinite, not a number or before t0, and a velocity of the wrong shape:
    refused with the value and the rule, before the observer moves; the samples before are kept."""
    traj, ctrl, obs, q0 = _setup(panda)
    tracker = Tracker(panda, traj, ctrl, obs, RATE, duration=0.01)
    tracker.start(1.0, q0)
    tracker.step(1.0, q0)
    q_hat_before = tracker.result().q_hat.copy()
    with pytest.raises(error, match=match):
        tracker.step(t, q0, v)
    assert tracker.n == 1
    np.testing.assert_array_equal(tracker.result().q_hat, q_hat_before)
    tracker.step(1.001, q0)  # the tracker still takes the next sample
    assert tracker.n == 2


def test_a_measurement_with_nan_is_refused_and_the_record_kept(panda):
    traj, ctrl, obs, q0 = _setup(panda)
    tracker = Tracker(panda, traj, ctrl, obs, RATE, duration=1.0)
    tracker.start(0.0, q0)
    tracker.step(0.0, q0)
    bad = q0.copy()
    bad[3] = np.nan
    with pytest.raises(NonFiniteError, match=r"Tracker.step: the measured q at t = 0.001 s contains NaN or inf"):
        tracker.step(1e-3, bad)
    assert tracker.n == 1 and tracker.result().t.shape == (1,)


def test_an_observer_that_needs_the_true_velocity_is_refused(panda):
    traj, ctrl, _, _ = _setup(panda)

    class Cheating(LinearVelocityObserver):
        needs_plant_velocity = True

    with pytest.raises(ConfigError, match=r"Cheating needs the plant's true velocity; .* positions only"):
        Tracker(panda, traj, ctrl, Cheating(panda), RATE)


def test_bench_row_reports_the_step_latency():
    """The bench row's keys and that it counts every step (timings are never asserted)."""
    from armtrack import bench

    row = bench.online_latency(bench.panda_setup(), t_final=0.05, repeats=2, paced_s=0.05)
    assert row["robot"] == "panda" and row["steps"] == 2 * 51 and row["paced_steps"] == 51
    assert 0 < row["p50_us"] <= row["p99_us"] <= row["max_us"] and row["goal_p99_us"] == 100.0
    assert 0 < row["paced_p50_us"] <= row["paced_p99_us"] <= row["paced_max_us"]


def test_steps_do_not_accumulate_memory(panda):
    """The record is preallocated: 2000 further steps leave the traced memory where it was
    (each step's temporaries are freed; nothing is appended)."""
    import tracemalloc

    traj, ctrl, obs, q0 = _setup(panda)
    tracker = Tracker(panda, traj, ctrl, obs, RATE, duration=3.0)
    tracker.start(0.0, q0)
    q = q0.copy()
    for k in range(100):  # warm-up: caches, first-call allocations
        tracker.step(k * 1e-3, q)
    tracemalloc.start()
    before = tracemalloc.take_snapshot()
    for k in range(100, 2100):
        tracker.step(k * 1e-3, q)
    after = tracemalloc.take_snapshot()
    tracemalloc.stop()
    grown = sum(s.size_diff for s in after.compare_to(before, "filename"))
    assert tracker.n == 2100
    assert grown < 4096, f"{grown} bytes kept by 2000 steps"


@pytest.mark.parametrize("name", ["panda", "kinova"])
@pytest.mark.parametrize("discretization", ["euler", "exact"])
def test_compiled_step_equals_the_python_step(panda, name, discretization):
    """The same tracker in C++ and in Python, driven by armtrack's plant with a few missed
    samples: the same record to round-off (1e-12 rad), continuous joints included (Kinova)."""
    if native.module() is None:
        pytest.skip("compiled sample period not built")
    robot = panda if name == "panda" else Robot.from_example("kinova")
    traj, ctrl, obs, q0 = _setup(robot, discretization)
    h, plant = 1.0 / RATE, PinocchioPlant.ideal(robot).start(1.0 / RATE)
    missed = {7, 8, 300}

    def drive():
        tracker = Tracker(robot, traj, ctrl, obs, RATE, duration=1.0)
        q, v = q0.copy(), np.zeros(robot.nv)
        tracker.start(3.0, q, q_hat0=q0)
        tau = np.zeros(robot.nv)
        for k in range(1001):
            if k not in missed:
                tau = tracker.step(3.0 + k * h, q, v).copy()
            q, v, _ = plant.step(k * h, q, v, tau)
        return tracker

    got = drive()
    with native.disabled():
        want = drive()
    assert got.step_info["implementation"] == "compiled" and want.step_info["implementation"] == "python"
    assert got.skipped == want.skipped == 3
    a, b = got.result(), want.result()
    for key in ("q", "q_hat"):
        assert float(np.abs(getattr(a, key) - getattr(b, key)).max()) <= 1e-12, key
    for key in ("v_hat", "tau"):
        assert float(np.abs(getattr(a, key) - getattr(b, key)).max()) <= 1e-10 * max(1.0, np.abs(getattr(b, key)).max())
