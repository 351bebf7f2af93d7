"""Identification from quantised positions and noisy torques of a simulated arm with known
parameters: the errors stay within the reported standard errors, and every output is physically
consistent (issue 20, §4).

The plant is PinocchioPlant on the paper arm with viscous damping, smooth Coulomb friction
(the law the identification fits, v_s = 0.01 rad/s) and rotor inertia; the controller tracks a
Fourier excitation at 1 kHz with a zero-order hold; the log keeps q quantised by a 16-bit encoder
and τ plus white noise (σ = 0.05 N·m), one row per sample.
"""

from __future__ import annotations

import numpy as np
import pytest

from armtrack import BacksteppingController, LinearVelocityObserver, simulate
from armtrack.identify import IdentifySettings, ModelTerms, MotionLog, identify
from armtrack.identify.consistent import pseudo_inertia
from armtrack.parts.plants import PinocchioPlant
from armtrack.trajectories import FourierSeries
from motions import random_fourier_at_rest

# on one worker (`make test` distributes with --dist loadgroup, one test at a time otherwise):
# the noisy identification runs once (its module fixtures), not once per worker
pytestmark = pytest.mark.xdist_group("identify_noise")

DAMPING, COULOMB, ARMATURE = np.array([0.3, 0.2]), np.array([1.0, 0.5]), np.array([0.05, 0.02])
H = 1e-3  # s
TORQUE_NOISE = 0.05  # N·m
BITS = 16
#: the largest error accepted, in reported standard errors (11 parameters: P(|z| > 4) ≈ 7e-4 each)
K_SIGMA = 4.0


def _excitation() -> FourierSeries:
    return random_fourier_at_rest(3, [0.3, -0.4], 0.25, 5, scale=0.25)


@pytest.fixture(scope="module")
def noisy(paper):
    traj = _excitation()
    plant = PinocchioPlant(paper, damping=DAMPING, friction=COULOMB, armature=ARMATURE)
    res = simulate(paper, traj, BacksteppingController(paper, 5, 30), LinearVelocityObserver(paper, 30),
                   plant=plant, mode="sampled", rate=1 / H, t_final=traj.duration, q0=traj.evaluate(0)[0],
                   check_stability=False)  # fmt: skip
    rng = np.random.default_rng(11)
    step = 2 * np.pi / 2**BITS
    q = np.round(res.q / step) * step
    tau = res.tau + TORQUE_NOISE * rng.standard_normal(res.tau.shape)
    return MotionLog(res.t, q, tau, paper.joint_names, source="simulated log")


@pytest.fixture(scope="module")
def result(paper, noisy):
    settings = IdentifySettings(terms=ModelTerms(friction_velocity=0.01), torque_shift=H / 2, min_velocity=0.0)
    return identify([noisy], paper, settings)


def _true_pi(result) -> np.ndarray:
    pi = result.regressor.nominal.copy()
    for term, values in (("damping", DAMPING), ("friction", COULOMB), ("armature", ARMATURE)):
        for j in range(2):
            pi[result.regressor.term_index(term, j)] = values[j]
    return pi


def test_errors_are_within_the_reported_standard_errors(result) -> None:
    truth = result.base.values(_true_pi(result))
    z = (result.beta - truth) / result.sigma
    assert np.all(np.abs(z) <= K_SIGMA), dict(
        zip([result.base.label(i) for i in range(11)], np.round(z, 2), strict=True)
    )
    # and the standard errors are small: every parameter the torque depends on is determined
    scale = np.maximum(np.abs(truth), 0.05 * np.max(np.abs(truth)))
    assert np.all(result.sigma / scale < 0.05)


def test_friction_and_rotor_inertia_are_recovered(result) -> None:
    terms = result.joint_terms()
    assert np.allclose(terms["damping"], DAMPING, atol=0.03)
    assert np.allclose(terms["friction"], COULOMB, rtol=0.03)
    assert abs(terms["armature"][1] - ARMATURE[1]) < 0.003  # joint 1's sits in link 1's I_xx


def test_every_output_is_physically_consistent(result) -> None:
    """Each link's own pseudo-inertia is positive definite (recomputed here from π), so its mass
    is positive and its inertia about the centre of mass satisfies the triangle inequalities;
    friction and rotor inertia are ≥ 0."""
    assert result.consistency.ok
    for p10 in result.own_links():
        assert np.linalg.eigvalsh(pseudo_inertia(p10)).min() > 0
        m, c = p10[0], p10[1:4] / p10[0]
        I_o = np.array([[p10[4], p10[5], p10[7]], [p10[5], p10[6], p10[8]], [p10[7], p10[8], p10[9]]])
        I_c = I_o - m * (c @ c * np.eye(3) - np.outer(c, c))
        e = np.linalg.eigvalsh(I_c)
        assert m > 0 and e.min() > 0 and e[0] + e[1] >= e[2] - 1e-12
    for term in ("damping", "friction", "armature"):
        assert np.all(result.joint_terms()[term] >= 0)


def test_the_filter_is_reported(result) -> None:
    info = result.filters[0]
    assert info["rate_hz"] == pytest.approx(1000.0)
    assert info["band_hz"] <= 1.05 and info["cutoff_hz"] > info["band_hz"]
    assert info["decimation"] > 1 and info["torque_shift_s"] == H / 2
