"""simulate_batch takes gains in the forms experiment files and simulate's users write (issue 13, §4)."""

from __future__ import annotations

import numpy as np
import pytest

from armtrack import Robot, simulate_batch
from armtrack.errors import ConfigError
from armtrack.gains import GainSet
from armtrack.models.closed_form import PAPER_PARAMS, mass_matrix
from armtrack.trajectories import paper_case

T = 0.3


@pytest.fixture(scope="module")
def paper() -> Robot:
    return Robot.paper_arm()


def _q(batch, i: int = 0) -> np.ndarray:
    return batch.run(i).q


def test_one_triple_and_a_mapping_are_the_same_gains_for_every_run(paper: Robot) -> None:
    q0s = np.array([[0.1, -0.2], [0.3, 0.1]])
    ref = simulate_batch(paper, paper_case(2, 2), q0s=q0s, gains=GainSet(2.0, 40.0, 30.0), t_final=T)
    for gains in ((2.0, 40.0, 30.0), {"Lambda1": 2.0, "K1": 40.0, "L_d": 30.0}, {"K1": 40.0}):
        batch = simulate_batch(paper, paper_case(2, 2), q0s=q0s, gains=gains, t_final=T)
        for i in range(2):
            np.testing.assert_array_equal(_q(batch, i), _q(ref, i))


def test_mdiag_scales_k1_by_each_runs_own_mass_matrix(paper: Robot) -> None:
    q0s = np.array([[0.1, -0.2], [0.3, 1.1]])
    batch = simulate_batch(paper, paper_case(2, 2), q0s=q0s, gains={"K1": "mdiag:30"}, t_final=T)
    for i, q0 in enumerate(q0s):
        k1 = 30.0 * np.diag(np.diag(mass_matrix(q0, PAPER_PARAMS)))  # the closed form, not Pinocchio
        one = simulate_batch(paper, paper_case(2, 2), q0s=q0s[i : i + 1], gains=GainSet(2.0, k1, 30.0), t_final=T)
        np.testing.assert_allclose(_q(batch, i), _q(one), rtol=0, atol=1e-12)


def test_bad_gain_forms_say_what_to_write(paper: Robot) -> None:
    with pytest.raises(ConfigError, match=r"gains\[0\] must be .* pass one tuple \(Lambda1, K1, L_d\)"):
        simulate_batch(paper, paper_case(2, 2), gains=[2.0, 30.0, 30.0], t_final=T)
    with pytest.raises(ConfigError, match=r"unknown gains \['K2'\]"):
        simulate_batch(paper, paper_case(2, 2), gains={"K2": 3.0}, t_final=T)
    with pytest.raises(ConfigError, match="'mdiag:' applies to K1 only"):
        simulate_batch(paper, paper_case(2, 2), gains={"L_d": "mdiag:3"}, t_final=T)
