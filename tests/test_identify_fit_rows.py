"""``min_velocity = "auto"`` (:mod:`armtrack.identify.fit_rows`): on a synthetic log with white
encoder noise of known standard deviation, the derivation's terms equal their independent
computation here — the filtered velocity's noise measured on the noise alone, the zero-phase
filter's window from its frequency response |H|², the motion's RMS acceleration in closed form —
and the fit uses exactly the rows above the per-joint thresholds, which identification.json records."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from armtrack.identify import IdentifySettings, MotionLog, identify, report
from armtrack.identify.filtering import prepare
from armtrack.identify.fit_rows import NOISE_MULTIPLE, WINDOW_SHARE
from motions import random_fourier_at_rest

RATE, CUTOFF = 1000.0, 20.0
SIGMA_Q = np.array([2e-5, 5e-4])  # rad: the second joint's noise sets its threshold
AMPLITUDE, OMEGA = np.array([0.3, 0.05]), np.array([2 * np.pi * 0.3, 2 * np.pi * 0.2])  # rad, rad/s


def _noisy_log(nv: int = 2, seed: int = 3):
    t = np.arange(0.0, 30.0, 1.0 / RATE)
    q = AMPLITUDE * np.sin(OMEGA * t[:, None])
    noise = np.random.default_rng(seed).standard_normal((len(t), nv)) * SIGMA_Q
    tau = np.zeros_like(q)
    return MotionLog(t, q + noise, tau, ("j1", "j2"), source="synthetic"), noise


def _window(sos) -> float:
    """t_w from |H|² (the zero-phase filter's response): its impulse response by inverse FFT."""
    n = 8192
    _, h = signal.sosfreqz(sos, worN=n // 2 + 1, whole=False, fs=RATE)
    impulse = np.fft.fftshift(np.fft.irfft(np.abs(h) ** 2, n))
    lag = (np.arange(n) - n // 2) / RATE
    share = np.cumsum(np.abs(impulse)) / np.sum(np.abs(impulse))
    lo = lag[np.searchsorted(share, (1 - WINDOW_SHARE) / 2)]
    hi = lag[np.searchsorted(share, (1 + WINDOW_SHARE) / 2)]
    return (hi - lo) / 2


def test_the_derivation_equals_its_independent_computation():
    log, noise = _noisy_log()
    p = prepare(log, cutoff=CUTOFF)
    d = p.info["min_velocity_auto"]
    sos = signal.butter(4, CUTOFF, fs=RATE, output="sos")
    edge = int(np.ceil(3.0 / CUTOFF * RATE))
    v_noise = np.gradient(signal.sosfiltfilt(sos, noise, axis=0), 1.0 / RATE, axis=0)[edge:-edge]
    assert np.allclose(d["position_noise_rad"], SIGMA_Q, rtol=0.03)
    assert np.allclose(d["velocity_noise_rad_s"], v_noise.std(axis=0), rtol=0.05)
    assert d["window_s"] == pytest.approx(_window(sos), abs=1.5 / RATE)
    a_rms = AMPLITUDE[0] * OMEGA[0] ** 2 / np.sqrt(2)  # joint 1: RMS of −A ω² sin(ω t), whole periods and more
    assert d["acceleration_rms_rad_s2"][0] == pytest.approx(a_rms, rel=0.02)
    # joint 1: the filter's window sets its threshold; joint 2 (a slow motion, noisy): its noise does
    assert d["min_velocity_rad_s"][0] == pytest.approx(a_rms * _window(sos), rel=0.03)
    assert d["min_velocity_rad_s"][1] == pytest.approx(NOISE_MULTIPLE * v_noise.std(axis=0)[1], rel=0.05)
    assert d["acceleration_rms_rad_s2"][1] * d["window_s"] < d["min_velocity_rad_s"][1]


def test_auto_fits_the_rows_above_each_joints_threshold(paper, tmp_path):
    traj = random_fourier_at_rest(7, [0.2, -0.3], 0.2, 2)
    t = np.arange(0.0, traj.duration, 1.0 / RATE)
    q, v, a = traj.evaluate_many(t)
    tau = np.stack([paper.inverse_dynamics(*s) for s in zip(q, v, a, strict=True)]) + 0.5 * np.tanh(v / 0.01)
    noisy = q + np.random.default_rng(1).standard_normal(q.shape) * 1e-5
    log = MotionLog(t, noisy, tau, paper.joint_names, source="paper arm")
    result = identify([log], paper, IdentifySettings(min_velocity="auto", cutoff=CUTOFF))
    thresholds = np.array(result.filters[0]["min_velocity_auto"]["min_velocity_rad_s"])
    p = prepare(log, cutoff=CUTOFF)
    assert result.rows_used == int(np.sum(np.abs(p.v) >= thresholds))
    info = report.to_dict(result)
    assert info["fit_rows"]["min_velocity"] == "auto"
    assert info["fit_rows"]["thresholds_rad_s"] == [thresholds.tolist()]
    assert info["fit_rows"]["derivation"][0]["rule"] == "max(K sigma_v, RMS(a) t_w)"
