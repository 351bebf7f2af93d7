"""``simulate_batch``: every run of a lockstep batch equals the single-run sampled loop.

The expected value of run i is ``simulate(..., mode="sampled")`` with run i's gains, initial
state and trajectory — the matrix form with Pinocchio's CRBA/Coriolis/gravity and one ABA per
RK4 stage — which the batch reproduces with the RNEA form and Pinocchio's parallel ABA/RNEA.
"""

from __future__ import annotations

import numpy as np
import pytest

from armtrack import BacksteppingController, LinearVelocityObserver, Robot, simulate
from armtrack.errors import ConfigError, DivergenceError, GainError, NonFiniteError, ShapeError
from armtrack.gains import GainSet
from armtrack.simulation import BatchResult, simulate_batch
from armtrack.trajectories import Sinusoid, paper_case

SERIES = ("q", "v", "q_hat", "v_hat", "q_ref", "v_ref", "a_ref", "tau")
TOL = 1e-10  # relative to each series' largest magnitude


def assert_same_run(got, want, tol: float = TOL) -> None:
    np.testing.assert_allclose(got.t, want.t, rtol=0, atol=1e-12)
    for key in SERIES:
        a, b = getattr(got, key), getattr(want, key)
        assert a.shape == b.shape, key
        scale = max(1.0, float(np.abs(b).max()))
        err = float(np.abs(a - b).max())
        assert err <= tol * scale, f"{key}: max difference {err:.3g} > {tol:g} × {scale:.3g}"


def single(robot, traj, g: GainSet, *, discretization="euler", **kw):
    """The single-run reference (its stability pre-check is not what these tests are about)."""
    return simulate(
        robot,
        traj,
        BacksteppingController(robot, g.Lambda1, g.K1),
        LinearVelocityObserver(robot, g.L_d, discretization=discretization),
        mode="sampled",
        check_stability=False,
        **kw,
    )


@pytest.fixture(scope="module")
def panda_case(panda: Robot):
    """Sinusoids about the SRDF posture; K1 = 30 · diag(M(q0)) is stable at 1 kHz, the paper's
    K1 = 30 is not (the wrist's inertia is ≈ 0.0065 kg·m²)."""
    q_ref = panda.reference_configuration()
    theta = panda.to_coordinates(q_ref)
    traj = Sinusoid(offset=theta, amplitude=0.2, frequency=np.linspace(0.2, 0.5, 7))
    K1 = 30.0 * np.diag(panda.mass_matrix(q_ref))
    return traj, theta, K1


def test_runs_over_initial_states_and_gains_equal_single_runs(paper: Robot) -> None:
    rng = np.random.default_rng(0)
    Q, _ = np.linalg.qr(rng.normal(size=(2, 2)))
    full_K1 = Q @ np.diag([25.0, 45.0]) @ Q.T
    q0s = np.array([[0.0, 0.0], [0.4, -0.3], [-0.2, 0.5], [0.1, 0.1]])
    v0s = np.array([[0.0, 0.0], [0.5, 0.0], [0.0, -1.0], [0.2, 0.2]])
    q_hat0s = q0s + np.array([[0.0, 0.0], [0.05, 0.0], [0.0, -0.05], [0.1, 0.1]])
    gains = [GainSet(), (3.0, full_K1, 25.0), GainSet([2.0, 3.0], [30.0, 20.0], [30.0, 40.0]), GainSet(1.5, 40.0, 50.0)]
    traj = paper_case(2)
    res = simulate_batch(paper, traj, q0s=q0s, v0s=v0s, q_hat0s=q_hat0s, gains=gains, t_final=3.0)
    assert isinstance(res, BatchResult) and res.info["num_threads"] == 1  # default: ≥ 32 runs per thread
    assert res.n_runs == 4 and res.q.shape == (4, 3001, 2)
    assert not res.diverged.any() and np.isnan(res.diverged_at).all()
    for i, g in enumerate(gains):
        g = g if isinstance(g, GainSet) else GainSet(*g)
        want = single(paper, traj, g, t_final=3.0, q0=q0s[i], v0=v0s[i], q_hat0=q_hat0s[i])
        assert_same_run(res.run(i), want)


def test_two_threads_give_the_runs_of_one(paper: Robot) -> None:
    q0s = np.random.default_rng(1).uniform(-0.5, 0.5, (5, 2))
    one = simulate_batch(paper, paper_case(2), q0s=q0s, t_final=0.5, num_threads=1)
    two = simulate_batch(paper, paper_case(2), q0s=q0s, t_final=0.5, num_threads=2)
    assert two.info["num_threads"] == 2
    for key in SERIES:
        np.testing.assert_array_equal(getattr(two, key), getattr(one, key))


def test_runs_over_trajectory_parameters_with_output_spacing_and_substeps(paper: Robot) -> None:
    trajs = [Sinusoid(offset=[0.1 * i, 0.0], amplitude=0.5 + 0.25 * i, frequency=0.1 + 0.1 * i) for i in range(3)]
    res = simulate_batch(paper, trajectories=trajs, t_final=2.0, rate=500.0, output_dt=0.01, substeps=2)
    assert res.t.shape == (201,)
    for i, traj in enumerate(trajs):
        want = single(paper, traj, GainSet(), t_final=2.0, rate=500.0, output_dt=0.01, substeps=2)
        assert_same_run(res.run(i), want)


def test_exact_observer_rule_and_gain_array(paper: Robot) -> None:
    gains = np.array([[[2.0, 2.0], [30.0, 30.0], [30.0, 30.0]], [[2.5, 1.5], [20.0, 35.0], [60.0, 45.0]]])
    q0s = np.array([[0.2, 0.1], [-0.1, 0.3]])
    res = simulate_batch(paper, paper_case(1), q0s=q0s, gains=gains, discretization="exact", t_final=2.0)
    for i in range(2):
        want = single(paper, paper_case(1), GainSet(*gains[i]), discretization="exact", t_final=2.0, q0=q0s[i])
        assert_same_run(res.run(i), want)
    assert res.run(1).info["L_d"] == [[60.0, 0.0], [0.0, 45.0]]


def test_one_diverging_run_is_frozen_and_the_others_go_on(panda: Robot, panda_case) -> None:
    traj, theta, K1 = panda_case
    q0s = theta + np.array([0.1, -0.05, 0.1, 0.0])[:, None]
    gains = [GainSet(2.0, K1, 30.0), GainSet(2.0, K1, 30.0), GainSet(2.0, 30.0, 30.0), GainSet(3.0, 1.5 * K1, 20.0)]
    res = simulate_batch(panda, traj, q0s=q0s, gains=gains, t_final=1.0)
    np.testing.assert_array_equal(res.diverged, [False, False, True, False])
    with pytest.raises(DivergenceError) as info:
        single(panda, traj, gains[2], t_final=1.0, q0=q0s[2])
    err = info.value
    assert res.diverged_at[2] == pytest.approx(err.time, abs=1e-12)
    assert res.diverged_joint[2] == err.joint
    assert res.n_samples[2] == len(err.partial.t) < res.t.size
    assert np.isnan(res.q[2, res.n_samples[2] :]).all()
    assert res.run(2).info["diverged_at"] == pytest.approx(err.time)
    assert_same_run(res.run(2), err.partial, tol=1e-9)  # up to the divergence, values up to ~1e3
    for i in (0, 1, 3):
        assert res.n_samples[i] == res.t.size
        assert_same_run(res.run(i), single(panda, traj, gains[i], t_final=1.0, q0=q0s[i]))
    metrics = res.metrics(settle_time=0.5)
    assert len(metrics) == 4 and all(m.max_tracking_error < 0.2 for m in (metrics[0], metrics[1], metrics[3]))
    assert res.summary()["n_diverged"] == 1
    assert res.robot_seconds == pytest.approx(3.0 + err.time)


def test_continuous_joints(panda: Robot) -> None:
    kinova = Robot.from_example("kinova")
    q_ref = kinova.reference_configuration()
    theta = kinova.to_coordinates(q_ref)
    traj = Sinusoid(offset=theta, amplitude=0.3, frequency=0.25)
    g = GainSet(2.0, 30.0 * np.diag(kinova.mass_matrix(q_ref)), 30.0)
    q0s = theta + np.array([[0.05] * 6, [-0.1] * 6])
    q0s[1, 0] += 2 * np.pi  # a full turn of a continuous joint is the same configuration
    res = simulate_batch(kinova, traj, q0s=q0s, gains=g, t_final=0.5)
    for i in range(2):
        assert_same_run(res.run(i), single(kinova, traj, g, t_final=0.5, q0=q0s[i]))


def test_result_is_read_only_and_indexable(paper: Robot) -> None:
    res = simulate_batch(paper, paper_case(2), q0s=np.zeros((2, 2)), t_final=0.1)
    with pytest.raises(ValueError, match="read-only"):
        res.q[0, 0, 0] = 1.0
    assert res.q_ref.shape == (2, 101, 2)
    np.testing.assert_array_equal(res.run(-1).q, res.run(1).q)
    with pytest.raises(IndexError, match="run index 2 out of range for a batch of 2 runs"):
        res.run(2)
    assert res.robot_seconds_per_second > 0
    assert res.info["form"] == "rnea" and res.info["num_threads"] == 1


# ---------------------------------------------------------------------- bad input
def test_per_run_arguments_must_agree_on_n(paper: Robot) -> None:
    with pytest.raises(ShapeError, match="disagree on the number of runs: q0s has 3, v0s has 2"):
        simulate_batch(paper, paper_case(2), q0s=np.zeros((3, 2)), v0s=np.zeros((2, 2)), t_final=0.1)


def test_exactly_one_of_trajectory_and_trajectories(paper: Robot) -> None:
    with pytest.raises(ConfigError, match=r"exactly one of trajectory .* got both"):
        simulate_batch(paper, paper_case(2), trajectories=[paper_case(1)], t_final=0.1)
    with pytest.raises(ConfigError, match="got neither"):
        simulate_batch(paper, t_final=0.1)


def test_bad_gains(paper: Robot) -> None:
    with pytest.raises(ShapeError, match=r"gains array must have shape \(N, 3, 2\)"):
        simulate_batch(paper, paper_case(2), gains=np.ones((2, 2, 2)), t_final=0.1)
    with pytest.raises(GainError, match=r"K1\[1\] must be positive definite"):
        simulate_batch(paper, paper_case(2), gains=[GainSet(), GainSet(K1=-1.0)], t_final=0.1)
    with pytest.raises(ConfigError, match=r"gains\[0\] must be a GainSet or a \(Lambda1, K1, L_d\) triple"):
        simulate_batch(paper, paper_case(2), gains=[(2.0, 30.0)], t_final=0.1)


def test_initial_states_must_be_rows(paper: Robot) -> None:
    with pytest.raises(ShapeError, match=r"q0s must be an \(N, n\) array, one row per run; got shape \(2,\)"):
        simulate_batch(paper, paper_case(2), q0s=np.zeros(2), t_final=0.1)


def test_oversized_recording_is_refused_before_running(paper: Robot) -> None:
    with pytest.raises(ConfigError, match=r"GiB .* pass a coarser output_dt"):
        simulate_batch(paper, paper_case(2), q0s=np.zeros((100, 2)), t_final=1000.0)


def test_timing_arguments_are_checked(paper: Robot) -> None:
    with pytest.raises(ConfigError, match="not a whole number of sample periods"):
        simulate_batch(paper, paper_case(2), t_final=0.0105)
    with pytest.raises(ConfigError, match="must be a multiple of the sample period"):
        simulate_batch(paper, paper_case(2), t_final=0.1, output_dt=0.0015)
    with pytest.raises(ConfigError, match="discretization must be one of"):
        simulate_batch(paper, paper_case(2), t_final=0.1, discretization="tustin")


def test_errors_name_the_run_and_the_expected_form(paper: Robot) -> None:
    q0s = np.array([[0.0, 0.0], [np.nan, 0.1]])
    with pytest.raises(NonFiniteError, match=r"q0s\[1\] contains NaN or inf"):
        simulate_batch(paper, paper_case(2), q0s=q0s, t_final=0.1)
    with pytest.raises(ShapeError, match=r"gains must be one GainSet for all runs, or one .* per run; got 5\.0"):
        simulate_batch(paper, paper_case(2), gains=5.0, t_final=0.1)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="velocity_bound must be a positive speed in rad/s, got 0"):
        simulate_batch(paper, paper_case(2), t_final=0.1, velocity_bound=0.0)
