"""The compiled sample period against the Python one: the same runs, the same numbers.

Each case runs the same ``simulate`` (or ``simulate_batch``) call twice, once on the compiled
parts (the default when the extension ``_armtrack_native`` is built) and once with it disabled
(:func:`armtrack.simulation.native.disabled`, as ``ARMTRACK_NO_NATIVE=1``), and asks for the
same trajectories to 1e-12 rad over 10 s. The Python path is the reference: it is the loop the
rest of the suite checks against closed forms and independent code.
"""

from __future__ import annotations

import logging
import os

import numpy as np
import pytest

from armtrack import BacksteppingController, LinearVelocityObserver, Robot, simulate
from armtrack.errors import DivergenceError
from armtrack.gains import GainSet
from armtrack.models import planar_arm
from armtrack.parts.actuators import Actuator
from armtrack.parts.observers import DirtyDerivativeObserver
from armtrack.parts.plants import PinocchioPlant
from armtrack.parts.sensors import Encoder
from armtrack.simulation import native, simulate_batch
from armtrack.trajectories import Sinusoid, paper_case

_MISSING = native.module() is None
if _MISSING and os.environ.get("ARMTRACK_REQUIRE_NATIVE", "") not in ("", "0"):  # CI: a missing build fails
    raise RuntimeError(f"ARMTRACK_REQUIRE_NATIVE is set but {native.unavailable_reason()}")
pytestmark = pytest.mark.skipif(
    _MISSING,
    reason=f"compiled sample period not available: {native.unavailable_reason()} "
    "(build it with `pip install -e .` where a C++ compiler exists)",
)

TOL_Q = 1e-12  # rad
SERIES = ("q", "v", "q_hat", "v_hat", "tau")


def both(fn):
    """``fn()`` on the compiled path and on the Python path."""
    got = fn()
    with native.disabled():
        want = fn()
    return got, want


def assert_equal_runs(got, want, tol_q: float = TOL_Q) -> None:
    assert got.info["sample_period"]["implementation"] == "compiled"
    assert want.info["sample_period"]["implementation"] == "python"
    assert got.t.shape == want.t.shape
    np.testing.assert_array_equal(got.t, want.t)
    for key in ("q", "q_hat"):
        err = float(np.abs(getattr(got, key) - getattr(want, key)).max())
        assert err <= tol_q, f"{key}: max difference {err:.3g} rad > {tol_q:g}"
    for key in ("v", "v_hat", "tau"):  # velocities and torques: round-off relative to their size
        a, b = getattr(got, key), getattr(want, key)
        scale = max(1.0, float(np.abs(b).max()))
        assert float(np.abs(a - b).max()) <= 1e-10 * scale, key


@pytest.fixture(scope="module")
def paper() -> Robot:
    return Robot.paper_arm()


@pytest.fixture(scope="module")
def panda() -> Robot:
    return Robot.from_example("panda", locked_joints=["panda_finger_joint1", "panda_finger_joint2"])


@pytest.fixture(scope="module")
def kinova() -> Robot:
    return Robot.from_example("kinova")


def _about_posture(robot: Robot, amplitude: float):
    """Sinusoids about the SRDF posture and K1 = 30 · diag(M) there (stable at 1 kHz)."""
    q_ref = robot.reference_configuration()
    theta = robot.to_coordinates(q_ref)
    traj = Sinusoid(offset=theta, amplitude=amplitude, frequency=np.linspace(0.2, 0.5, robot.nv))
    return traj, theta, 30.0 * np.diag(robot.mass_matrix(q_ref))


def _sampled(robot, traj, ctrl, obs, **kw):
    return simulate(robot, traj, ctrl, obs, mode="sampled", check_stability=False, **kw)


@pytest.mark.parametrize(("form", "rule"), [("matrix", "euler"), ("rnea", "exact")])
def test_paper_arm_10s(paper: Robot, form: str, rule: str) -> None:
    traj = paper_case(2)
    got, want = both(
        lambda: _sampled(
            paper, traj, BacksteppingController(paper, form=form), LinearVelocityObserver(paper, discretization=rule),
            t_final=10.0, q0=[0.3, -0.2],
        )
    )  # fmt: skip
    assert_equal_runs(got, want)


def test_panda_10s(panda: Robot) -> None:
    traj, theta, K1 = _about_posture(panda, 0.2)
    got, want = both(
        lambda: _sampled(
            panda, traj, BacksteppingController(panda, 2.0, K1, form="rnea"), LinearVelocityObserver(panda),
            t_final=10.0, q0=theta + 0.1,
        )
    )  # fmt: skip
    assert_equal_runs(got, want)


def test_kinova_continuous_joints_10s(kinova: Robot) -> None:
    assert kinova.nq != kinova.nv
    traj, theta, K1 = _about_posture(kinova, 0.25)  # 0.25 · 2π · 0.5 Hz keeps to joint 6 limit
    q0 = theta + 0.05
    q0[0] += 2 * np.pi  # a full turn of a continuous joint: the same configuration
    got, want = both(
        lambda: _sampled(kinova, traj, BacksteppingController(kinova, 2.0, K1), LinearVelocityObserver(kinova),
                         t_final=10.0, q0=q0)
    )  # fmt: skip
    assert_equal_runs(got, want)


def test_plant_sensor_actuator_effects(paper: Robot) -> None:
    """Damping, friction, armature and a constant disturbance; a noisy 12-bit encoder with a
    one-sample delay; saturation, a rate limit and a one-sample actuator delay."""
    traj = paper_case(2)
    plant = PinocchioPlant(
        paper, damping=0.1, friction=0.3, friction_velocity=0.05, armature=[0.02, 0.01], disturbance=[0.5, -0.2]
    )
    sensor = Encoder.bits(12, noise_std=1e-4, seed=3, delay=1)
    actuator = Actuator(limits=[40.0, 8.0], rate_limit=2000.0, delay=1)
    got, want = both(
        lambda: _sampled(
            paper, traj, BacksteppingController(paper), LinearVelocityObserver(paper), t_final=5.0, plant=plant,
            sensor=sensor, actuator=actuator,
        )
    )  # fmt: skip
    assert_equal_runs(got, want)
    assert got.info["actuator"] == want.info["actuator"]
    assert got.info["actuator"]["saturated_fraction"] > 0  # the limits did act
    for key in ("samples", "delay", "seed"):
        assert got.info["sensor"][key] == want.info["sensor"][key]
    assert got.info["sensor"]["max_quantisation_noise_error"] == pytest.approx(
        want.info["sensor"]["max_quantisation_noise_error"], rel=1e-12
    )


def test_dirty_derivative_observer_on_kinova(kinova: Robot) -> None:
    traj, theta, K1 = _about_posture(kinova, 0.2)
    got, want = both(
        lambda: _sampled(kinova, traj, BacksteppingController(kinova, 2.0, K1), DirtyDerivativeObserver(kinova, 200.0),
                         t_final=2.0, q0=theta)
    )  # fmt: skip
    assert_equal_runs(got, want)


@pytest.mark.parametrize("name", ["paper", "panda", "kinova"])
def test_batch_equals_python_batch(name: str, paper: Robot, panda: Robot, kinova: Robot) -> None:
    robot = {"paper": paper, "panda": panda, "kinova": kinova}[name]
    if name == "paper":
        traj, theta, K1 = paper_case(2), np.zeros(2), 30.0
    else:
        traj, theta, K1 = _about_posture(robot, 0.2)
    rng = np.random.default_rng(1)
    q0s = theta + rng.uniform(-0.1, 0.1, (5, robot.nv))
    gains = [GainSet(2.0, K1 * (1 + 0.1 * i), 30.0 + 5 * i) for i in range(5)]
    t_final = 10.0 if name == "paper" else 2.0
    got, want = both(lambda: simulate_batch(robot, traj, q0s=q0s, gains=gains, t_final=t_final, output_dt=0.01))
    assert got.info["sample_period"]["implementation"] == "compiled"
    assert want.info["sample_period"]["implementation"] == "python"
    for key in ("q", "q_hat"):
        err = float(np.abs(getattr(got, key) - getattr(want, key)).max())
        assert err <= TOL_Q, f"{key}: {err:.3g}"
    for key in ("v", "v_hat", "tau"):
        b = getattr(want, key)
        assert float(np.abs(getattr(got, key) - b).max()) <= 1e-10 * max(1.0, float(np.abs(b).max())), key
    np.testing.assert_array_equal(got.n_samples, want.n_samples)


def test_batch_divergence_matches(paper: Robot) -> None:
    """A run that diverges stops at the same time, on the same joint, on both paths."""
    q0s = np.zeros((3, 2))
    gains = [GainSet(2.0, 30.0, 30.0), GainSet(2.0, 30.0, 3000.0), GainSet(2.0, 30.0, 40.0)]
    got, want = both(lambda: simulate_batch(paper, paper_case(2), q0s=q0s, gains=gains, t_final=1.0))
    np.testing.assert_array_equal(got.diverged, want.diverged)
    assert got.diverged.tolist() == [False, True, False]
    np.testing.assert_allclose(got.diverged_at, want.diverged_at, rtol=0, atol=1e-12)
    assert got.diverged_joint == want.diverged_joint
    np.testing.assert_array_equal(got.n_samples, want.n_samples)
    n = int(got.n_samples[1])
    np.testing.assert_allclose(got.q[1, :n], want.q[1, :n], rtol=0, atol=1e-9)


def test_single_run_divergence_matches(paper: Robot) -> None:
    def run():
        with pytest.raises(DivergenceError, match="simulation diverged at t") as err:
            _sampled(paper, paper_case(2), BacksteppingController(paper), LinearVelocityObserver(paper, 3000.0),
                     t_final=1.0)  # fmt: skip
        return err.value

    got, want = both(run)
    assert got.time == pytest.approx(want.time, abs=1e-12)
    assert got.joint == want.joint
    assert len(got.partial.t) == len(want.partial.t)


def test_components_without_compiled_form_run_in_python(paper: Robot) -> None:
    plant = PinocchioPlant(paper, damping=0.0, friction=0.0, disturbance=lambda t: np.array([0.1, 0.0]))
    res = _sampled(paper, paper_case(2), None, None, t_final=0.1, plant=plant)
    info = res.info["sample_period"]
    assert info["implementation"] == "python"
    assert "plant PinocchioPlant has no compiled form" in info["reason"]


def test_disabled_by_environment(paper: Robot, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(native.ENV_DISABLE, "1")
    res = _sampled(paper, paper_case(2), None, None, t_final=0.1)
    assert res.info["sample_period"] == {"implementation": "python", "reason": "disabled by ARMTRACK_NO_NATIVE"}


def test_other_pinocchio_version_falls_back_once(paper: Robot, monkeypatch, caplog) -> None:
    mod = native.module()
    monkeypatch.setattr(mod, "PINOCCHIO_VERSION", "0.0.1")
    monkeypatch.setattr(native, "_loaded", {})
    with caplog.at_level(logging.WARNING, logger="armtrack"):
        for _ in range(3):
            res = _sampled(paper, paper_case(2), None, None, t_final=0.05)
    assert res.info["sample_period"]["implementation"] == "python"
    assert "built against Pinocchio 0.0.1" in res.info["sample_period"]["reason"]
    notices = [r for r in caplog.records if "Python path" in r.getMessage()]
    assert len(notices) == 1  # once, not per run


def test_batch_with_stages_equals_python_batch(paper: Robot) -> None:
    """Friction, a noisy delayed encoder (each run draws the same seeded noise) and drives with
    limits, rate limit and delay, in a batch."""
    plant = PinocchioPlant(paper, damping=0.1, friction=0.3, friction_velocity=0.05, armature=0.01)
    sensor = Encoder.bits(12, noise_std=1e-4, seed=5, delay=1)
    actuator = Actuator(limits=[40.0, 8.0], rate_limit=2000.0, delay=1)
    q0s = np.array([[0.0, 0.0], [0.2, -0.1], [-0.1, 0.3]])
    got, want = both(
        lambda: simulate_batch(
            paper, paper_case(2), q0s=q0s, t_final=3.0, plant=plant, sensor=sensor, actuator=actuator
        )
    )
    assert got.info["sample_period"]["implementation"] == "compiled"
    for key in ("q", "q_hat"):
        assert float(np.abs(getattr(got, key) - getattr(want, key)).max()) <= TOL_Q, key
    assert float(np.abs(got.tau - want.tau).max()) <= 1e-10 * max(1.0, float(np.abs(want.tau).max()))


def test_batch_thread_choice_does_not_change_the_numbers(paper: Robot) -> None:
    """64 runs: a few are timed on one thread and on two, the rest run on the faster count."""
    rng = np.random.default_rng(2)
    q0s = rng.uniform(-0.2, 0.2, (64, 2))
    gains = [GainSet(2.0, 30.0 + i, 30.0) for i in range(64)]
    got, want = both(lambda: simulate_batch(paper, paper_case(2), q0s=q0s, gains=gains, t_final=0.5))
    assert sum(got.info["thread_runs"].values()) == 64
    assert float(np.abs(got.q - want.q).max()) <= TOL_Q


# ---------------------------------------------------------------------- forms and full gains
def test_auto_form_runs_rnea_compiled_and_equals_the_python_matrix_form(panda: Robot) -> None:
    """The default form ("auto") runs the RNEA form in C++ and the matrix form in Python: the
    same numbers to round-off (Property 3), here over 10 s on the Panda."""
    traj, theta, K1 = _about_posture(panda, 0.2)
    got, want = both(
        lambda: _sampled(panda, traj, BacksteppingController(panda, 2.0, K1), LinearVelocityObserver(panda),
                         t_final=10.0, q0=theta + 0.1)
    )  # fmt: skip
    assert_equal_runs(got, want)
    assert got.info["sample_period"]["torque_form"] == "rnea"
    explicit = _sampled(
        panda, traj, BacksteppingController(panda, 2.0, K1, form="matrix"), LinearVelocityObserver(panda),
        t_final=0.01, q0=theta,
    )  # fmt: skip
    assert explicit.info["sample_period"]["torque_form"] == "matrix"  # an explicit form is kept


def test_full_gain_matrices(paper: Robot) -> None:
    """Symmetric positive-definite gains with off-diagonal terms (the dense products in C++)."""
    L1 = np.array([[2.0, 0.4], [0.4, 1.5]])
    K1 = np.array([[30.0, -5.0], [-5.0, 20.0]])
    Ld = np.array([[40.0, 6.0], [6.0, 25.0]])
    got, want = both(
        lambda: _sampled(paper, paper_case(2), BacksteppingController(paper, L1, K1), LinearVelocityObserver(paper, Ld),
                         t_final=10.0, q0=[0.3, -0.2])
    )  # fmt: skip
    assert_equal_runs(got, want)


# ---------------------------------------------------------------------- continuous mode
def _continuous(robot, traj, ctrl, obs, **kw):
    return simulate(robot, traj, ctrl, obs, mode="continuous", rtol=1e-9, atol=1e-9, output_dt=1e-3, **kw)


def assert_equal_continuous(got, want, tol_q: float = TOL_Q) -> None:
    """Compiled and Python right-hand sides: the same solver steps, the same trajectories."""
    assert got.info["rhs"]["implementation"] == "compiled"
    assert want.info["rhs"]["implementation"] == "python"
    np.testing.assert_array_equal(got.t, want.t)
    for key in ("q", "q_hat"):
        err = float(np.abs(getattr(got, key) - getattr(want, key)).max())
        assert err <= tol_q, f"{key}: max difference {err:.3g} rad > {tol_q:g}"
    for key in ("v", "v_hat", "tau"):
        a, b = getattr(got, key), getattr(want, key)
        assert float(np.abs(a - b).max()) <= 1e-10 * max(1.0, float(np.abs(b).max())), key


def test_continuous_paper_arm_with_friction_and_disturbance(paper: Robot) -> None:
    plant = PinocchioPlant(
        paper, damping=0.1, friction=0.3, friction_velocity=0.1, armature=0.01, disturbance=[0.2, -0.1]
    )
    got, want = both(
        lambda: _continuous(paper, paper_case(2), BacksteppingController(paper), LinearVelocityObserver(paper),
                            t_final=10.0, q0=[0.3, -0.2], plant=plant)
    )  # fmt: skip
    assert_equal_continuous(got, want)


def test_continuous_saturation_within_the_solvers_own_round_off_sensitivity(paper: Robot) -> None:
    """With torque limits the right-hand side has kinks, where the adaptive solver's step
    choice amplifies round-off: the Python path itself moves by ~1e-9 rad when q(0) moves by
    1e-15 rad. The compiled path must stay within a small multiple of that spread."""
    act = Actuator(limits=[60.0, 12.0])

    def run(q0):
        return _continuous(paper, paper_case(2), BacksteppingController(paper), LinearVelocityObserver(paper),
                           t_final=10.0, q0=q0, actuator=act)  # fmt: skip

    got = run([0.3, -0.2])
    with native.disabled():
        want, nudged = run([0.3, -0.2]), run([0.3 + 1e-15, -0.2])
    assert got.info["rhs"]["implementation"] == "compiled"
    assert float(np.abs(got.tau[:, 1]).max()) == pytest.approx(12.0)  # the limit did act
    spread = float(np.abs(nudged.q - want.q).max())
    err = float(np.abs(got.q - want.q).max())
    assert 0 < spread < 1e-7
    assert err <= 20 * spread, f"compiled − Python {err:.3g} rad against the Python path's own spread {spread:.3g}"


def test_continuous_panda_10s(panda: Robot) -> None:
    traj, theta, K1 = _about_posture(panda, 0.2)
    got, want = both(
        lambda: _continuous(panda, traj, BacksteppingController(panda, 2.0, K1), LinearVelocityObserver(panda, 30.0),
                            t_final=10.0, q0=theta + 0.05)
    )  # fmt: skip
    assert_equal_continuous(got, want)


def test_continuous_kinova_within_the_solvers_own_round_off_sensitivity(kinova: Robot) -> None:
    """Continuous joints. On this run the solver meets a borderline step decision, so even the
    Python path moves by ~1e-8 rad when q(0) moves by 1e-15 rad; the compiled path must stay
    within a small multiple of that spread (and is exact to 1e-12 where no such decision
    occurs: the paper arm and the Panda above)."""
    traj, theta, K1 = _about_posture(kinova, 0.2)
    q0 = theta + 0.05

    def run(q):
        return _continuous(kinova, traj, BacksteppingController(kinova, 2.0, K1), LinearVelocityObserver(kinova, 30.0),
                           t_final=10.0, q0=q)  # fmt: skip

    got = run(q0)
    with native.disabled():
        want, nudged = run(q0), run(q0 + np.r_[1e-15, np.zeros(kinova.nv - 1)])
    assert got.info["rhs"]["implementation"] == "compiled"
    spread = float(np.abs(nudged.q - want.q).max())
    err = float(np.abs(got.q - want.q).max())
    assert err <= max(TOL_Q, 20 * spread), f"compiled − Python {err:.3g} rad, Python's own spread {spread:.3g}"
    assert err < 1e-6


class _SlowerFilter(DirtyDerivativeObserver):
    """A subclass that changes the rule: its compiled form would not be its rule."""

    def velocity(self, t, q, ref, state):
        return 0.5 * super().velocity(t, q, ref, state)


def test_continuous_without_compiled_form_runs_in_python(paper: Robot) -> None:
    res = _continuous(paper, paper_case(2), None, _SlowerFilter(paper, 200.0), t_final=0.1)
    assert res.info["rhs"]["implementation"] == "python"
    assert "observer _SlowerFilter has no compiled continuous form" in res.info["rhs"]["reason"]


def test_planar_chain_full_gains_substeps_and_stride(tmp_path) -> None:
    """A 4-link planar chain with full gains, 2 RK4 substeps and a row every 2 samples, in a
    fast transient (|q̇| up to ~160 rad/s), where round-off grows: even the Python path moves
    by ~5e-13 rad when q(0) moves by 1e-15 rad. Compiled against Python within a small
    multiple of that spread, in both forms and both observer rules."""
    planar_arm(4, path=tmp_path / "planar4.urdf")
    robot = Robot.from_urdf(tmp_path / "planar4.urdf")
    n, rng = robot.nv, np.random.default_rng(7)
    theta = robot.to_coordinates(robot.reference_configuration())
    traj = Sinusoid(offset=theta, amplitude=0.2, frequency=0.3)
    d = np.sqrt(np.diag(robot.mass_matrix(robot.reference_configuration())))

    def spd(lo, hi):
        Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
        return Q @ np.diag(rng.uniform(lo, hi, n)) @ Q.T

    L1, K1, Ld = spd(1.5, 3.0), d[:, None] * spd(20.0, 40.0) * d, spd(20.0, 40.0)
    q0 = theta + rng.uniform(-0.05, 0.05, n)
    for form in ("matrix", "rnea"):
        for rule in ("euler", "exact"):

            def run(q, form=form, rule=rule):
                return _sampled(robot, traj, BacksteppingController(robot, L1, K1, form=form),
                                LinearVelocityObserver(robot, Ld, discretization=rule), t_final=0.5,
                                output_dt=0.002, substeps=2, q0=q)  # fmt: skip

            got = run(q0)
            with native.disabled():
                want, nudged = run(q0), run(q0 + np.r_[1e-15, np.zeros(n - 1)])
            assert got.info["sample_period"]["implementation"] == "compiled"
            spread = float(np.abs(nudged.q - want.q).max())
            err = float(np.abs(got.q - want.q).max())
            assert err <= max(TOL_Q, 10 * spread), f"{form}/{rule}: {err:.3g} rad, Python's own spread {spread:.3g}"
