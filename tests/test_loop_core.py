"""The one loop core: its period used one sample at a time, the per-run and batch forms of
the parts against the plain methods, the plant-velocity mechanism, any observer in the
sampled-loop check, and the import direction simulation ← analysis."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pinocchio as pin
import pytest

from armtrack import BacksteppingController, LinearVelocityObserver, Robot, simulate, simulate_batch
from armtrack.analysis import check_loop
from armtrack.errors import DivergenceError
from armtrack.gains import GainSet
from armtrack.parts.controllers import ComputedTorqueController
from armtrack.parts.observers import DirtyDerivativeObserver, ModelBasedObserver, Observer
from armtrack.parts.plants import PinocchioPlant
from armtrack.reference import Reference
from armtrack.simulation import native
from armtrack.simulation.period import Period
from armtrack.trajectories import Sinusoid, paper_case


class TrueVelocity(Observer):
    """Reads the plant's q̇ (``needs_plant_velocity``): the ideal velocity source."""

    needs_plant_velocity = True

    def __init__(self, robot: Robot) -> None:
        self.robot, self.tangent_size = robot, robot.nv

    def initial_state(self, q_hat0, v_hat0=None):
        return np.asarray(q_hat0, dtype=float).copy()

    def velocity(self, t, q, ref, state, *, plant_velocity=None):
        return np.array(plant_velocity, dtype=float)

    def position(self, state):
        return state

    def derivative(self, t, q, ref, state, tau, *, v_hat=None):
        return np.zeros(self.robot.nv)

    def retract(self, state, delta):
        return state + delta

    def step(self, t, q, ref, state, tau, dt, ref_next, *, v_hat=None):
        return q.copy()


def test_the_period_one_sample_at_a_time_reproduces_simulate(paper: Robot) -> None:
    """What an online tracker does: the per-run forms, called by hand, give simulate's rows."""
    h, n = 1e-3, 200
    q0 = np.array([0.1, -0.1])
    with native.disabled():  # the Python sample period, bit for bit (the compiled one agrees to round-off)
        res = simulate(paper, paper_case(2), mode="sampled", t_final=n * h, q0=q0, check_stability=False)
    ctrl, obs = BacksteppingController(paper), LinearVelocityObserver(paper)
    period = Period(observer=obs.start(q0, h), controller=ctrl.start(h), plant=PinocchioPlant.ideal(paper).start(h))
    traj = paper_case(2)
    q, v = q0.copy(), np.zeros(2)
    for k in range(n):
        ref, ref_next = (Reference(*traj.evaluate(t)) for t in (k * h, (k + 1) * h))
        np.testing.assert_array_equal(q, res.q[k])
        q, v, _dx, v_hat, tau = period(k * h, q, v, ref, ref_next)
        np.testing.assert_array_equal(tau, res.tau[k])
        np.testing.assert_array_equal(v_hat, res.v_hat[k])


@pytest.mark.parametrize("form", ["matrix", "rnea"])
def test_per_run_forms_equal_the_plain_methods(paper: Robot, form: str) -> None:
    rng = np.random.default_rng(2)
    ctrl = BacksteppingController(paper, [2.0, 3.0], [[30.0, 5.0], [5.0, 20.0]], form=form)
    obs = LinearVelocityObserver(paper, [30.0, 25.0])
    fast_c, fast_o = ctrl.start(1e-3), obs.start(np.array([0.2, 0.1]), 1e-3)
    state = obs.initial_state(np.array([0.2, 0.1]))
    for _ in range(5):
        q, v_hat, qd, vd, ad = rng.normal(size=(5, 2))
        ref = Reference(qd, vd, ad)
        np.testing.assert_allclose(fast_c.torque(0.0, q, v_hat, ref), ctrl.torque(0.0, q, v_hat, ref), rtol=1e-13)
        np.testing.assert_allclose(fast_o.velocity(0.0, q, ref), obs.velocity(0.0, q, ref, state), rtol=1e-14)


def test_plant_velocity_reaches_only_an_observer_that_asks(paper: Robot) -> None:
    for mode in ("sampled", "continuous"):
        res = simulate(paper, paper_case(2), None, TrueVelocity(paper), mode=mode, t_final=6.0, q0=[0.1, -0.1])
        np.testing.assert_array_equal(res.v_hat, res.v)
        assert res.metrics(settle_time=5.0).max_tracking_error < 1e-3


def test_components_without_batch_forms_run_in_a_batch_one_at_a_time(paper: Robot) -> None:
    """On the Python path (these parts also have compiled forms, held equal elsewhere)."""
    q0s = np.array([[0.1, -0.1], [0.05, 0.1]])
    pairs = [
        (ComputedTorqueController(paper), DirtyDerivativeObserver(paper, 80.0)),
        (BacksteppingController(paper), ModelBasedObserver(paper)),
    ]
    for ctrl, obs in pairs:
        with native.disabled():
            batch = simulate_batch(paper, paper_case(2), q0s=q0s, t_final=0.5, controllers=ctrl, observers=obs)
        for i, q0 in enumerate(q0s):
            one = simulate(paper, paper_case(2), ctrl, obs, mode="sampled", t_final=0.5, q0=q0)
            assert np.abs(batch.run(i).q - one.q).max() < 1e-10
            assert np.abs(batch.run(i).q_hat - one.q_hat).max() < 1e-10
    assert batch.info["batch_forms"]["observer"] == "LoopedObserverBatch"


def test_sampled_check_accepts_any_observer(paper: Robot) -> None:
    """The dirty-derivative loop: ρ < 1 at 1 kHz; at a rate the check calls unstable
    everywhere, the simulation diverges."""
    posture = Sinusoid(offset=[0.3, 0.4], amplitude=0.0, frequency=1.0)
    obs = DirtyDerivativeObserver(paper, 400.0)
    ctrl = BacksteppingController(paper, 2.0, 30.0)
    ok = check_loop(paper, ctrl, obs, posture, 1000.0, t_lin=0.0, find_h_max=True)
    assert ok.stable and ok.h_max is not None and 1e-3 < ok.h_max < 1.0
    slow = 0.7 / ok.h_max  # a rate below the smallest stable one
    bad = check_loop(paper, ctrl, obs, posture, slow, t_lin=0.0, find_h_max=False)
    assert bad.unstable_everywhere
    h = 1.0 / slow
    with pytest.raises(DivergenceError):
        simulate(
            paper, posture, ctrl, obs, mode="sampled", rate=slow, t_final=round(5.0 / h) * h, q0=[0.31, 0.41],
            check_stability=False,
        )  # fmt: skip
    mb = check_loop(paper, ctrl, ModelBasedObserver(paper), posture, 1000.0, t_lin=0.0, find_h_max=False)
    assert len(mb.rho_per_time) == 1 and mb.stable


def test_simulation_does_not_import_analysis() -> None:
    code = "import sys, armtrack.simulation, armtrack.simulation; print('armtrack.analysis' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"


def test_batch_forms_of_the_paper_pair_on_continuous_joints() -> None:
    """Kinova-like arm (continuous joints): the batch forms equal single runs there too."""
    robot = Robot.from_example("double_pendulum_continuous")
    traj = Sinusoid(offset=[3.0, -3.0], amplitude=0.3, frequency=[0.3, 0.5])
    q0s = np.array([[3.05, -2.95], [2.9, -3.1]])
    batch = simulate_batch(robot, traj, q0s=q0s, t_final=0.5, gains=GainSet(2.0, 0.5, 30.0))
    assert not batch.diverged.any()
    for i, q0 in enumerate(q0s):
        ctrl, obs = BacksteppingController(robot, 2.0, 0.5), LinearVelocityObserver(robot, 30.0)
        one = simulate(robot, traj, ctrl, obs, mode="sampled", t_final=0.5, q0=q0, check_stability=False)
        assert np.abs(batch.run(i).q - one.q).max() < 1e-9
    assert pin.neutral(robot.model).size == 4
