"""Encoders (quantisation, noise) and model mismatch (scaled inertia)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from armtrack import BacksteppingController, LinearVelocityObserver, Robot, simulate
from armtrack.errors import ConfigError, DynamicsLintError, ShapeError
from armtrack.models import closed_form as cf
from armtrack.parts.sensors import Encoder
from armtrack.trajectories import paper_case


def test_quantisation_rounds_to_the_nearest_step(paper: Robot) -> None:
    enc = Encoder.bits(12)
    step = 2 * np.pi / 4096
    q = np.array([0.3, -1.234567])
    meas = enc.measure(paper, q, enc.generator())
    np.testing.assert_allclose(meas, step * np.round(q / step), atol=1e-15)
    assert np.all(np.abs(meas - q) <= step / 2 + 1e-15)


def test_noise_has_the_stated_standard_deviation_and_is_reproducible(paper: Robot) -> None:
    enc = Encoder(noise_std=(1e-3, 2e-3), seed=7)
    rng = enc.generator()
    q = np.array([0.5, 0.5])
    samples = np.array([enc.measure(paper, q, rng) for _ in range(20000)]) - q
    np.testing.assert_allclose(samples.std(axis=0), [1e-3, 2e-3], rtol=0.03)
    np.testing.assert_allclose(samples.mean(axis=0), 0.0, atol=5e-5)
    again = enc.measure(paper, q, enc.generator())
    np.testing.assert_array_equal(again - q, samples[0])


def test_encoder_on_continuous_joints_stays_on_the_circle(kinova: Robot) -> None:
    enc = Encoder(resolution=1e-3, noise_std=1e-3, seed=1)
    q = kinova.random_configuration(np.random.default_rng(3))
    meas = enc.measure(kinova, q, enc.generator())
    kinova.check_q(meas)  # unit (cos, sin) pairs
    assert np.max(np.abs(kinova.difference(q, meas))) < 6e-3


def test_encoder_rejects_negative_settings() -> None:
    with pytest.raises(ConfigError, match="noise_std must be finite and ≥ 0"):
        Encoder(noise_std=-1.0)
    with pytest.raises(ConfigError, match="bits must be a positive integer"):
        Encoder.bits(0)
    with pytest.raises(ConfigError, match="bits must be a positive integer, got 'x'"):
        Encoder.bits("x")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="resolution must be finite and ≥ 0, one number or one per joint"):
        Encoder(resolution="fine")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="seed must be an integer, got 'x'"):
        Encoder(seed="x")  # type: ignore[arg-type]
    assert Encoder.bits(16.0).resolution == 2 * np.pi / 2**16
    with pytest.raises(dataclasses.FrozenInstanceError):
        Encoder().seed = 3  # type: ignore[misc]


def test_encoder_with_the_wrong_number_of_joints(paper: Robot) -> None:
    enc = Encoder(resolution=(1e-3, 1e-3, 1e-3))
    with pytest.raises(ShapeError, match=r"resolution has 3 entries but robot 'two_link_arm' has 2 joints"):
        enc.measure(paper, np.zeros(2), enc.generator())
    with pytest.raises(ShapeError, match="has 2 joints"):
        simulate(paper, paper_case(2), t_final=0.01, mode="sampled", sensor=enc)


def test_scaled_inertia_scales_the_closed_form(paper: Robot) -> None:
    q, v = np.array([0.4, -0.9]), np.array([1.0, -2.0])
    heavy = paper.with_scaled_inertia(1.1)
    np.testing.assert_allclose(heavy.mass_matrix(q), 1.1 * cf.mass_matrix(q), rtol=1e-12)
    np.testing.assert_allclose(heavy.coriolis_matrix(q, v), 1.1 * cf.coriolis_matrix(q, v), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(heavy.gravity(q), 1.1 * cf.gravity(q), rtol=1e-12)
    # one factor per body: doubling link 2 is the closed form with m2 and I2 doubled
    p = cf.TwoLinkParams(m2=10.0, I2=0.208)
    np.testing.assert_allclose(paper.with_scaled_inertia([1.0, 2.0]).mass_matrix(q), cf.mass_matrix(q, p), rtol=1e-12)
    np.testing.assert_allclose(paper.mass_matrix(q), cf.mass_matrix(q), rtol=1e-12)  # the original is untouched


def test_scaled_inertia_rejects_non_positive_factors(paper: Robot) -> None:
    with pytest.raises(DynamicsLintError, match="scales must be finite and > 0"):
        paper.with_scaled_inertia([1.0, 0.0])


# ---------------------------------------------------------------------- in the sampled loop
def test_an_ideal_encoder_changes_nothing(paper: Robot) -> None:
    # resolution 0 and no noise: the generic loop with a sensor must equal the inlined fast loop
    plain = simulate(paper, paper_case(2), t_final=2.0, mode="sampled")
    sensed = simulate(paper, paper_case(2), t_final=2.0, mode="sampled", sensor=Encoder())
    np.testing.assert_allclose(sensed.q, plain.q, atol=1e-12)
    np.testing.assert_allclose(sensed.tau, plain.tau, atol=1e-9)


def test_quantisation_and_noise_limit_the_tracking_accuracy(paper: Robot) -> None:
    # A 16-bit encoder (step 9.6e-5 rad) leaves an error of the order of the step; noise of
    # 1e-4 rad std passes through K1 L_d into the torque, so the error grows but stays bounded.
    step = 2 * np.pi / 2**16
    coarse = simulate(paper, paper_case(2), t_final=6.0, mode="sampled", sensor=Encoder.bits(16))
    noisy = simulate(paper, paper_case(2), t_final=6.0, mode="sampled", sensor=Encoder.bits(16, 1e-4, seed=3))
    ideal = simulate(paper, paper_case(2), t_final=6.0, mode="sampled")
    e_ideal, e_coarse, e_noisy = (r.metrics(3.0).max_tracking_error for r in (ideal, coarse, noisy))
    assert e_ideal < e_coarse < 10 * step
    assert e_coarse < e_noisy < 1e-2
    again = simulate(paper, paper_case(2), t_final=6.0, mode="sampled", sensor=Encoder.bits(16, 1e-4, seed=3))
    np.testing.assert_array_equal(again.q, noisy.q)  # seeded: the same run twice


def test_a_sensor_needs_the_sampled_mode(paper: Robot) -> None:
    with pytest.raises(ConfigError, match="use mode='sampled'"):
        simulate(paper, paper_case(1), t_final=1.0, sensor=Encoder.bits(12))


def test_model_mismatch_leaves_a_bounded_tracking_error(paper: Robot) -> None:
    # The controller believes the links are 20 % heavier: no exact convergence any more. The
    # error is set by the torque mismatch (mostly gravity: 0.2 ‖G‖ ≤ 0.2 · 49 N·m) against the
    # position stiffness of eq. (14) at equilibrium, 1 + K1 Λ1 = 61 N·m/rad: at most ≈ 0.16 rad
    # per joint, ≈ 0.23 rad in norm.
    wrong = paper.with_scaled_inertia(1.2)
    exact = simulate(paper, paper_case(2), t_final=8.0)
    mismatched = simulate(
        paper, paper_case(2), BacksteppingController(wrong), LinearVelocityObserver(wrong), t_final=8.0
    )
    e_exact, e_wrong = exact.metrics(5.0).max_tracking_error, mismatched.metrics(5.0).max_tracking_error
    g_max = 5 * 9.81 * 0.25 + 5 * 9.81 * (0.5 + 0.25)  # |G1| at q = 0, closed form
    assert e_exact < 1e-4 < 1e-2 < e_wrong < np.sqrt(2) * 0.2 * g_max / (1 + 30 * 2)
