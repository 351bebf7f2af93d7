"""The sampled loop of ``simulate`` against a straightforward implementation written here.

The reference below spells the sampled closed loop out from the equations, one sample at a
time, with Robot's M, C, G, ABA and Lie-group operations and plain numpy gains: observer (15)
with forward Euler (or its exact rule), torque (14), zero-order hold, ``substeps`` RK4 steps of
the plant, divergence test after each period, a row every ``every`` samples. It does not use
armtrack's controller, observer or simulator.

These are the tests of the Python sample period (its per-run "inlined" forms and the generic
one), so the compiled sample period is switched off here; ``tests/test_native.py`` holds the
compiled path to this Python one.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm

from armtrack import BacksteppingController, LinearVelocityObserver, Robot, simulate
from armtrack.analysis.sampled import SampledLoopWarning
from armtrack.errors import ConfigError, DivergenceError, ShapeError
from armtrack.models import planar_arm
from armtrack.parts.sensors import Encoder
from armtrack.simulation import native
from armtrack.trajectories import Sinusoid, paper_case

SERIES = ("q", "v", "q_hat", "v_hat", "q_ref", "v_ref", "a_ref", "tau")
TOL = 1e-12  # relative to each series' largest magnitude


@pytest.fixture(autouse=True)
def _python_sample_period():
    with native.disabled():
        yield


def reference_loop(
    plant: Robot,
    model: Robot,
    trajectory,
    L1: np.ndarray,
    K1: np.ndarray,
    Ld: np.ndarray,
    *,
    q0: np.ndarray,
    v0: np.ndarray,
    q_hat0: np.ndarray,
    t_final: float,
    rate: float = 1000.0,
    every: int = 1,
    substeps: int = 1,
    exact: bool = False,
    bound: float = 1e3,
    measure: Callable[[np.ndarray], np.ndarray] | None = None,
) -> tuple[dict[str, np.ndarray], tuple[float, int] | None]:
    """Rows of the loop; ``model`` is the controller's robot; ``measure`` maps the true q to the
    one controller and observer see (default: exact). Returns (rows, None) or, if the loop
    diverged, (rows up to then, (time, index of the first joint whose speed left the bound))."""
    h = 1.0 / rate
    n = round(t_final * rate)
    dt = h / substeps
    q, v, q_hat = q0.copy(), v0.copy(), q_hat0.copy()
    # a continuous joint's recorded angle starts at the value nearest θ_d(0) (not 2π away)
    theta0 = plant.to_coordinates(q0)
    th_d0 = trajectory.evaluate(0.0)[0]
    cont = [j.idx_v for j in plant.joints if j.kind == "continuous"]
    theta0[cont] = th_d0[cont] + (theta0[cont] - th_d0[cont] + np.pi) % (2 * np.pi) - np.pi
    x = np.zeros(plant.nv)
    gain_exact = np.eye(plant.nv) - expm(-Ld * h)
    rows: dict[str, list] = {k: [] for k in ("t", *SERIES)}
    for k in range(n + 1):
        t = k * h
        th_d, v_d, a_d = trajectory.evaluate(t)
        q_d = plant.to_configuration(th_d)
        y = q if measure is None else measure(q)  # what the encoders report
        v_hat = v_d + Ld @ plant.difference(q_hat, y)  # (15)
        z1 = plant.difference(q_d, y)  # (7)
        v_r = v_d - L1 @ z1  # (11)
        tau = (  # (14)
            model.mass_matrix(y) @ a_d
            + model.coriolis_matrix(y, v_hat) @ v_r
            - z1
            - K1 @ (v_hat - v_r)
            + model.gravity(y)
        )
        if k % every == 0:
            theta = theta0 + x
            for key, val in zip(
                ("t", *SERIES),
                (t, theta, v, theta - plant.difference(q_hat, q), v_hat, th_d, v_d, a_d, tau),
                strict=True,
            ):
                rows[key].append(val)
        if k == n:
            break
        if exact:
            th_next = trajectory.evaluate(t + h)[0]
            step = plant.difference(q_d, plant.to_configuration(th_next)) + gain_exact @ plant.difference(q_hat, y)
        else:
            step = h * v_hat
        q_hat = plant.integrate(q_hat, step)
        for _ in range(substeps):

            def f(dq: np.ndarray, w: np.ndarray, q: np.ndarray = q, tau: np.ndarray = tau) -> np.ndarray:
                return plant.forward_dynamics(plant.integrate(q, dq), w, tau)

            k1v, k1a = v, f(np.zeros(plant.nv), v)
            k2v = v + 0.5 * dt * k1a
            k2a = f(0.5 * dt * k1v, k2v)
            k3v = v + 0.5 * dt * k2a
            k3a = f(0.5 * dt * k2v, k3v)
            k4v = v + dt * k3a
            k4a = f(dt * k3v, k4v)
            dx = dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
            q = plant.integrate(q, dx)
            x = x + dx
            v = v + dt / 6.0 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
        bad_v = [j for j in range(plant.nv) if not abs(v[j]) <= bound]  # NaN fails too
        if bad_v or np.any(np.abs(x) > 1e3 * max(1.0, bound)) or not np.all(np.isfinite(q_hat)):
            return {key: np.array(val) for key, val in rows.items()}, (t + h, bad_v[0] if bad_v else -1)
    return {key: np.array(val) for key, val in rows.items()}, None


def assert_same(result, rows: dict[str, np.ndarray], tol: float = TOL) -> None:
    np.testing.assert_allclose(result.t, rows["t"], rtol=0, atol=1e-12)
    for key in SERIES:
        got, want = getattr(result, key), rows[key]
        assert got.shape == want.shape, key
        scale = max(1.0, float(np.abs(want).max()))
        err = float(np.abs(got - want).max())
        assert err <= tol * scale, f"{key}: max difference {err:.3g} > {tol:g} × {scale:.3g}"


PAPER_GAINS = (2.0 * np.eye(2), 30.0 * np.eye(2), 30.0 * np.eye(2))


def test_paper_case2_10s_default(paper: Robot) -> None:
    """The documented default run: paper arm, Case 2, 10 s, 1 kHz, q(0) = q̂(0) = 0."""
    res = simulate(paper, paper_case(2), mode="sampled", t_final=10.0)
    z = np.zeros(2)
    rows, div = reference_loop(paper, paper, paper_case(2), *PAPER_GAINS, q0=z, v0=z, q_hat0=z, t_final=10.0)
    assert div is None
    assert_same(res, rows)


def test_full_gains_offset_start_output_spacing_and_substeps(paper: Robot) -> None:
    rng = np.random.default_rng(0)
    Q, _ = np.linalg.qr(rng.normal(size=(2, 2)))
    L1, K1, Ld = (Q @ np.diag(d) @ Q.T for d in ([2.0, 3.0], [25.0, 40.0], [20.0, 35.0]))
    q0, v0, qh0 = np.array([0.3, -0.2]), np.array([1.0, -0.5]), np.array([0.25, -0.1])
    traj = paper_case(1)
    res = simulate(
        paper,
        traj,
        BacksteppingController(paper, L1, K1),
        LinearVelocityObserver(paper, Ld),
        mode="sampled",
        t_final=2.0,
        rate=500.0,
        output_dt=0.01,
        substeps=3,
        q0=q0,
        v0=v0,
        q_hat0=qh0,
    )
    rows, _ = reference_loop(
        paper, paper, traj, L1, K1, Ld, q0=q0, v0=v0, q_hat0=qh0, t_final=2.0, rate=500.0, every=5, substeps=3
    )
    assert len(res.t) == 201
    assert_same(res, rows)


def test_exact_observer_rule(paper: Robot) -> None:
    q0 = np.array([0.2, 0.1])
    obs = LinearVelocityObserver(paper, 30.0, discretization="exact")
    res = simulate(paper, paper_case(2), None, obs, mode="sampled", t_final=2.0, q0=q0, q_hat0=np.zeros(2))
    rows, _ = reference_loop(
        paper, paper, paper_case(2), *PAPER_GAINS, q0=q0, v0=np.zeros(2), q_hat0=np.zeros(2), t_final=2.0, exact=True
    )
    assert_same(res, rows)


def test_rnea_form_in_the_loop(paper: Robot) -> None:
    res = simulate(paper, paper_case(2), BacksteppingController(paper, form="rnea"), mode="sampled", t_final=3.0)
    z = np.zeros(2)
    rows, _ = reference_loop(paper, paper, paper_case(2), *PAPER_GAINS, q0=z, v0=z, q_hat0=z, t_final=3.0)
    assert_same(res, rows)


def test_controller_model_differs_from_the_plant(paper: Robot, tmp_path: Path) -> None:
    """The controller computes M, C, G in its own model (here 10 % heavier links)."""
    path = tmp_path / "heavier.urdf"
    planar_arm(2, masses=5.5, path=path)
    heavier = Robot.from_urdf(path)
    q0 = np.array([0.1, 0.1])
    res = simulate(paper, paper_case(2), BacksteppingController(heavier), mode="sampled", t_final=2.0, q0=q0)
    rows, _ = reference_loop(paper, heavier, paper_case(2), *PAPER_GAINS, q0=q0, v0=np.zeros(2), q_hat0=q0, t_final=2.0)
    assert_same(res, rows)
    same_model, _ = reference_loop(
        paper, paper, paper_case(2), *PAPER_GAINS, q0=q0, v0=np.zeros(2), q_hat0=q0, t_final=2.0
    )
    assert np.abs(res.tau - same_model["tau"]).max() > 1e-3  # the model really was used


def test_panda_with_gains_scaled_by_the_inertia(panda: Robot) -> None:
    q_ref = panda.reference_configuration()
    theta = panda.to_coordinates(q_ref)
    traj = Sinusoid(offset=theta, amplitude=0.2, frequency=np.linspace(0.2, 0.5, 7))
    K1 = np.diag(30.0 * np.diag(panda.mass_matrix(q_ref)))
    ctrl = BacksteppingController(panda, 2.0, K1)
    res = simulate(panda, traj, ctrl, mode="sampled", t_final=2.0, q0=theta + 0.1)
    q0 = theta + 0.1
    rows, div = reference_loop(
        panda, panda, traj, 2.0 * np.eye(7), K1, 30.0 * np.eye(7), q0=q0, v0=np.zeros(7), q_hat0=q0, t_final=2.0
    )
    assert div is None
    assert_same(res, rows)


def test_continuous_joints_take_the_generic_path() -> None:
    kinova = Robot.from_example("kinova")
    theta = kinova.to_coordinates(kinova.reference_configuration())
    traj = Sinusoid(offset=theta, amplitude=0.3, frequency=0.25)
    K1 = np.diag(30.0 * np.diag(kinova.mass_matrix(kinova.reference_configuration())))
    q0 = kinova.to_configuration(theta + 0.05)
    res = simulate(kinova, traj, BacksteppingController(kinova, 2.0, K1), mode="sampled", t_final=0.5, q0=q0)
    rows, _ = reference_loop(
        kinova, kinova, traj, 2.0 * np.eye(6), K1, 30.0 * np.eye(6), q0=q0, v0=np.zeros(6), q_hat0=q0, t_final=0.5
    )
    assert_same(res, rows)


class _Backstepping(BacksteppingController):
    """The same controller under another type: simulate() then takes its generic loop."""


class _Linear(LinearVelocityObserver):
    """The same observer under another type: simulate() then takes its generic loop."""


def _spd(rng: np.random.Generator, n: int, lo: float, hi: float) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return Q @ np.diag(rng.uniform(lo, hi, n)) @ Q.T


@pytest.fixture(scope="module")
def planar4(tmp_path_factory: pytest.TempPathFactory) -> Robot:
    path = tmp_path_factory.mktemp("planar") / "planar4.urdf"
    planar_arm(4, path=path)
    return Robot.from_urdf(path)


@pytest.mark.parametrize("discretization", ["euler", "exact"])
@pytest.mark.parametrize("form", ["matrix", "rnea"])
@pytest.mark.parametrize("name", ["paper", "panda", "planar4"])
def test_inlined_and_generic_loops_agree_with_full_gains(
    name: str, form: str, discretization: str, request: pytest.FixtureRequest
) -> None:
    """Both loops against the reference, with full (non-diagonal) gains, 2 RK4 substeps and a
    recording stride; K1 = D^½ S D^½ with D = diag(M(q0)) keeps the light wrists stable."""
    robot: Robot = request.getfixturevalue(name)
    n = robot.nv
    rng = np.random.default_rng(7)
    q_ref = robot.reference_configuration()
    theta = robot.to_coordinates(q_ref)
    traj = Sinusoid(offset=theta, amplitude=0.2, frequency=0.3)
    d = np.sqrt(np.diag(robot.mass_matrix(q_ref)))
    L1, K1, Ld = _spd(rng, n, 1.5, 3.0), d[:, None] * _spd(rng, n, 20.0, 40.0) * d, _spd(rng, n, 20.0, 40.0)
    q0 = theta + rng.uniform(-0.05, 0.05, n)
    kw = dict(mode="sampled", t_final=0.5, output_dt=0.002, substeps=2, q0=q0, check_stability=False)
    fast = simulate(
        robot, traj, BacksteppingController(robot, L1, K1, form=form),
        LinearVelocityObserver(robot, Ld, discretization=discretization), **kw,
    )  # fmt: skip
    generic = simulate(
        robot, traj, _Backstepping(robot, L1, K1, form=form),
        _Linear(robot, Ld, discretization=discretization), **kw,
    )  # fmt: skip
    rows, div = reference_loop(
        robot, robot, traj, L1, K1, Ld, q0=q0, v0=np.zeros(n), q_hat0=q0, t_final=0.5, every=2, substeps=2,
        exact=discretization == "exact",
    )  # fmt: skip
    assert div is None and len(fast.t) == 251
    assert_same(fast, rows)
    assert_same(generic, rows)
    for key in SERIES:  # the two loops differ only in the association of a few sums
        scale = max(1.0, float(np.abs(getattr(generic, key)).max()))
        assert np.abs(getattr(fast, key) - getattr(generic, key)).max() <= 1e-12 * scale, key


def test_generic_loop_with_an_encoder_matches_the_reference(paper: Robot) -> None:
    """sensor=: controller and observer see θ_meas = Δ · round((θ + n) / Δ), n ~ N(0, σ²) drawn per
    sample from default_rng(seed); the result records the true state."""
    step, sigma, seed = 2 * np.pi / 2**14, 2e-4, 11
    enc = Encoder(resolution=step, noise_std=sigma, seed=seed)
    noise = np.random.default_rng(seed)

    def measure(q: np.ndarray) -> np.ndarray:  # the paper arm: joint coordinates are q
        return step * np.round((q + sigma * noise.standard_normal(2)) / step)

    q0 = np.array([0.1, -0.1])
    rng = np.random.default_rng(8)
    L1, K1, Ld = _spd(rng, 2, 1.5, 3.0), _spd(rng, 2, 20.0, 40.0), _spd(rng, 2, 20.0, 40.0)
    res = simulate(
        paper, paper_case(2), BacksteppingController(paper, L1, K1), LinearVelocityObserver(paper, Ld),
        mode="sampled", t_final=2.0, q0=q0, sensor=enc,
    )  # fmt: skip
    rows, div = reference_loop(
        paper, paper, paper_case(2), L1, K1, Ld, q0=q0, v0=np.zeros(2), q_hat0=q0, t_final=2.0, measure=measure
    )
    assert div is None
    # the controller's inputs agree to round-off; the plant's round-off (≈1e-15 per step) is
    # hidden from the feedback by the quantiser, so it is not damped and grows to ≈1e-10
    assert_same(res, rows, tol=1e-9)
    ideal, _ = reference_loop(paper, paper, paper_case(2), L1, K1, Ld, q0=q0, v0=np.zeros(2), q_hat0=q0, t_final=2.0)
    assert np.abs(res.tau - ideal["tau"]).max() > 1e-2  # the encoder really was in the loop
    assert res.info["sensor"]["type"] == "encoder" and res.info["sensor"]["samples"] == 2001


def test_divergence_time_and_partial_match_the_reference(panda: Robot) -> None:
    """The paper's K1 = 30 against the Panda's wrist inertia diverges at 1 kHz."""
    theta = panda.to_coordinates(panda.reference_configuration())
    traj = Sinusoid(offset=theta, amplitude=0.2, frequency=np.linspace(0.2, 0.5, 7))
    q0 = theta + 0.1
    with (
        pytest.warns(SampledLoopWarning, match="predicted UNSTABLE"),
        pytest.raises(DivergenceError, match="raise the rate, lower the gains") as info,
    ):
        simulate(panda, traj, mode="sampled", t_final=2.0, q0=q0)
    eye = np.eye(7)
    rows, div = reference_loop(
        panda, panda, traj, 2.0 * eye, 30.0 * eye, 30.0 * eye, q0=q0, v0=np.zeros(7), q_hat0=q0, t_final=2.0
    )
    assert div is not None
    t_div, joint = div
    err = info.value
    assert err.time == pytest.approx(t_div, abs=1e-12)
    assert err.joint == panda.joint_names[joint]
    assert f"joint '{err.joint}' velocity reached" in str(err) and ".partial" in str(err)
    partial = err.partial
    assert partial.t[-1] == pytest.approx(t_div - 1e-3, abs=1e-12)
    assert_same(partial, rows, tol=1e-9)


# ---------------------------------------------------------------------- bad input
def test_a_controller_or_observer_of_another_robot_is_refused(paper: Robot, panda: Robot) -> None:
    with pytest.raises(ShapeError, match=r"controller was built for robot 'panda' \(nq = 7, nv = 7\).*'two_link_arm'"):
        simulate(paper, paper_case(2), BacksteppingController(panda), mode="sampled", t_final=0.1)
    with pytest.raises(ShapeError, match=r"observer was built for robot 'panda'.*build the observer with the plant's"):
        simulate(paper, paper_case(2), None, LinearVelocityObserver(panda), t_final=0.1)


def test_settings_are_checked_before_running(paper: Robot) -> None:
    with pytest.raises(ConfigError, match=r"substeps must be an integer ≥ 1, got 1\.5"):
        simulate(paper, paper_case(2), mode="sampled", t_final=0.1, substeps=1.5, check_stability=False)
    with pytest.raises(ConfigError, match="velocity_bound must be a positive speed in rad/s, got -1"):
        simulate(paper, paper_case(2), mode="sampled", t_final=0.1, velocity_bound=-1)
    with pytest.raises(ConfigError, match=r"output_dt must be a positive number of seconds ≤ t_final, got -0\.01"):
        simulate(paper, paper_case(2), t_final=0.1, output_dt=-0.01)
