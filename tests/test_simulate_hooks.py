"""simulate()'s own safeguards: the sampled-loop stability warning and the choice of the
starting angle of continuous joints."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from armtrack import Robot, simulate
from armtrack.analysis.sampled import SampledLoopWarning
from armtrack.errors import DivergenceError
from armtrack.trajectories import Sinusoid, paper_case

FINGERS = ["panda_finger_joint1", "panda_finger_joint2"]


def test_panda_with_the_paper_gains_at_1khz_is_predicted_unstable_before_it_diverges() -> None:
    panda = Robot.from_example("panda", locked_joints=FINGERS)
    theta0 = panda.to_coordinates(panda.reference_configuration())
    ref = Sinusoid(offset=theta0, amplitude=0.1, frequency=0.2)
    with (
        pytest.warns(SampledLoopWarning, match=r"UNSTABLE at 1000 Hz.*ρ = 1\.0\d+"),
        pytest.raises(DivergenceError, match="diverged"),
    ):
        simulate(panda, ref, t_final=2.0, mode="sampled", rate=1000.0, q0=theta0)


def test_a_stable_sampled_loop_runs_without_warning() -> None:
    arm = Robot.paper_arm()
    with warnings.catch_warnings():
        warnings.simplefilter("error", SampledLoopWarning)
        simulate(arm, paper_case(1), t_final=1.0, mode="sampled", rate=1000.0)


def test_continuous_joint_starts_at_the_angle_nearest_the_reference() -> None:
    # Kinova's joint 1 is continuous. A reference at 3.1 rad and a start 0.1 rad past it
    # (3.2 rad, stored as (cos, sin)) must be recorded as 3.2, not as its wrapped −3.083.
    kinova = Robot.from_example("kinova")
    theta_ref = kinova.to_coordinates(kinova.reference_configuration())
    theta_ref[0] = 3.1
    ref = Sinusoid(offset=theta_ref, amplitude=0.0, frequency=0.1)
    start = theta_ref.copy()
    start[0] += 0.1
    res = simulate(kinova, ref, t_final=0.01, q0=kinova.to_configuration(start))
    assert res.q[0, 0] == pytest.approx(3.2, abs=1e-12)
    assert np.max(np.abs(res.q - res.q_ref)) < 0.11
