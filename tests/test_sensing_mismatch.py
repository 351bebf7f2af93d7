"""Encoders (quantisation, noise) and model mismatch (scaled inertia)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from armtrack import Robot
from armtrack.errors import ConfigError, DynamicsLintError
from armtrack.models import closed_form as cf
from armtrack.sensing import Encoder


@pytest.fixture(scope="module")
def arm() -> Robot:
    return Robot.paper_arm()


@pytest.fixture(scope="module")
def kinova() -> Robot:
    return Robot.from_example("kinova")


def test_quantisation_rounds_to_the_nearest_step(arm: Robot) -> None:
    enc = Encoder.bits(12)
    step = 2 * np.pi / 4096
    q = np.array([0.3, -1.234567])
    meas = enc.measure(arm, q, enc.generator())
    np.testing.assert_allclose(meas, step * np.round(q / step), atol=1e-15)
    assert np.all(np.abs(meas - q) <= step / 2 + 1e-15)


def test_noise_has_the_stated_standard_deviation_and_is_reproducible(arm: Robot) -> None:
    enc = Encoder(noise_std=(1e-3, 2e-3), seed=7)
    rng = enc.generator()
    q = np.array([0.5, 0.5])
    samples = np.array([enc.measure(arm, q, rng) for _ in range(20000)]) - q
    np.testing.assert_allclose(samples.std(axis=0), [1e-3, 2e-3], rtol=0.03)
    np.testing.assert_allclose(samples.mean(axis=0), 0.0, atol=5e-5)
    again = enc.measure(arm, q, enc.generator())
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
    with pytest.raises(dataclasses.FrozenInstanceError):
        Encoder().seed = 3  # type: ignore[misc]


def test_scaled_inertia_scales_the_closed_form(arm: Robot) -> None:
    q, v = np.array([0.4, -0.9]), np.array([1.0, -2.0])
    heavy = arm.with_scaled_inertia(1.1)
    np.testing.assert_allclose(heavy.mass_matrix(q), 1.1 * cf.mass_matrix(q), rtol=1e-12)
    np.testing.assert_allclose(heavy.coriolis_matrix(q, v), 1.1 * cf.coriolis_matrix(q, v), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(heavy.gravity(q), 1.1 * cf.gravity(q), rtol=1e-12)
    # one factor per body: doubling link 2 is the closed form with m2 and I2 doubled
    p = cf.TwoLinkParams(m2=10.0, I2=0.208)
    np.testing.assert_allclose(arm.with_scaled_inertia([1.0, 2.0]).mass_matrix(q), cf.mass_matrix(q, p), rtol=1e-12)
    np.testing.assert_allclose(arm.mass_matrix(q), cf.mass_matrix(q), rtol=1e-12)  # the original is untouched


def test_scaled_inertia_rejects_non_positive_factors(arm: Robot) -> None:
    with pytest.raises(DynamicsLintError, match="scales must be finite and > 0"):
        arm.with_scaled_inertia([1.0, 0.0])
