"""Sensor and actuator stages in the sampled loop, against a plain-numpy loop written here
(the paper arm's closed form), and the error floors they leave against back-of-envelope bounds."""

from __future__ import annotations

from collections import deque

import numpy as np
import pytest

from armtrack import Robot, simulate, simulate_batch
from armtrack.errors import ConfigError
from armtrack.models import closed_form as cf
from armtrack.parts.actuators import Actuator
from armtrack.parts.sensors import Encoder
from armtrack.trajectories import paper_case

LAMBDA1, K1, L_D = 2.0, 30.0, 30.0


def numpy_loop(t_final, *, res=0.0, sigma=0.0, seed=0, d_meas=0, limits=None, rate_lim=None, d_act=0, rate=1000.0):
    """The paper's sampled loop with encoder (quantise(θ + noise), delay d_meas) and drives
    (delay d_act, rate limit, clip); returns q and the applied τ at every sample."""
    h = 1.0 / rate
    n = round(t_final * rate)
    q, v, q_hat = np.array([0.1, -0.1]), np.zeros(2), np.array([0.1, -0.1])
    rng = np.random.default_rng(seed)
    meas_line, act_line = deque(), deque()
    last = None
    qs, taus = [], []
    for k in range(n + 1):
        t = k * h
        m = q + (sigma * rng.standard_normal(2) if sigma else 0.0)
        if res:
            m = res * np.round(m / res)
        meas_line.append(m)
        y = meas_line[0] if len(meas_line) <= d_meas else meas_line.popleft()
        qd, vd, ad = np.full(2, np.sin(t)), np.full(2, np.cos(t)), np.full(2, -np.sin(t))
        v_hat = vd + L_D * (y - q_hat)
        z1 = y - qd
        v_r = vd - LAMBDA1 * z1
        u = cf.mass_matrix(y) @ ad + cf.coriolis_matrix(y, v_hat) @ v_r - z1 - K1 * (v_hat - v_r) + cf.gravity(y)
        act_line.append(u)
        w = act_line[0] if len(act_line) <= d_act else act_line.popleft()
        if rate_lim is not None and last is not None:
            w = np.clip(w, last - rate_lim * h, last + rate_lim * h)
        if limits is not None:
            w = np.clip(w, -limits, limits)
        last = tau = w
        qs.append(q)
        taus.append(tau)
        if k == n:
            break
        q_hat = q_hat + h * v_hat

        def f(qq, vv, tau=tau):
            return np.linalg.solve(cf.mass_matrix(qq), tau - cf.coriolis_matrix(qq, vv) @ vv - cf.gravity(qq))

        a1 = f(q, v)
        v2 = v + h / 2 * a1
        a2 = f(q + h / 2 * v, v2)
        v3 = v + h / 2 * a2
        a3 = f(q + h / 2 * v2, v3)
        v4 = v + h * a3
        a4 = f(q + h * v3, v4)
        q = q + h / 6 * (v + 2 * v2 + 2 * v3 + v4)
        v = v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
    return np.array(qs), np.array(taus)


def run(paper, t_final=2.0, **kw):
    return simulate(paper, paper_case(2), mode="sampled", t_final=t_final, q0=[0.1, -0.1], check_stability=False, **kw)


def test_encoder_delay_and_noise_match_the_numpy_loop(paper: Robot) -> None:
    enc = Encoder.bits(12, noise_std=1e-4, seed=5, delay=2)
    res = run(paper, sensor=enc)
    q, _ = numpy_loop(2.0, res=2 * np.pi / 2**12, sigma=1e-4, seed=5, d_meas=2)
    # the plant's round-off is hidden from the feedback by the quantiser and grows (≈1e-10)
    assert np.abs(res.q - q).max() < 1e-8
    assert res.info["sensor"]["delay"] == 2 and res.info["sensor"]["samples"] == 2001


def test_actuator_delay_rate_limit_and_saturation_match_the_numpy_loop(paper: Robot) -> None:
    act = Actuator(limits=[60.0, 20.0], rate_limit=2000.0, delay=1)
    res = run(paper, actuator=act)
    q, tau = numpy_loop(2.0, limits=np.array([60.0, 20.0]), rate_lim=2000.0, d_act=1)
    assert np.abs(res.q - q).max() < 1e-9
    assert np.abs(res.tau - tau).max() < 1e-7
    # the recorded fractions are those of the numpy loop's torques at the limits
    at_limit = np.any(np.isclose(np.abs(tau), [60.0, 20.0], rtol=0, atol=1e-12), axis=1)
    rep = res.info["actuator"]
    assert rep["saturated_fraction"] == pytest.approx(at_limit.mean(), abs=1.5e-3)
    assert 0.0 < rep["saturated_fraction"] < 1.0 and rep["rate_limited_fraction"] > 0
    assert rep["limits"] == [60.0, 20.0]


def test_urdf_limits_and_batch_stage_equal_single_runs(paper: Robot) -> None:
    act = Actuator()  # URDF effort limits (500 N·m on the paper arm): never reached here
    assert act.torque_limits(paper).tolist() == paper.effort_limits.tolist()
    stage = Actuator(limits=30.0, delay=1)
    enc = Encoder.bits(14, delay=1)
    q0s = np.array([[0.1, -0.1], [0.0, 0.2]])
    batch = simulate_batch(paper, paper_case(2), q0s=q0s, t_final=1.0, sensor=enc, actuator=stage)
    for i, q0 in enumerate(q0s):
        one = simulate(
            paper, paper_case(2), mode="sampled", t_final=1.0, q0=q0, sensor=enc, actuator=stage,
            check_stability=False,
        )  # fmt: skip
        assert np.abs(batch.run(i).q - one.q).max() < 1e-8
    assert "actuator" in batch.info and batch.info["sensor"]["delay"] == 1


def test_quantisation_error_floor_against_its_bound(paper: Robot) -> None:
    """Envelope: the loop makes the measurement track q_d, so the true q is off by at most the
    quantisation error, res/2 per joint, amplified little by the loop at these frequencies;
    the steady error of a 10-bit encoder is between res/10 and 2 × res/2 (and shrinks with it)."""
    floors = []
    for bits in (10, 12):
        res_ = 2 * np.pi / 2**bits
        r = run(paper, t_final=8.0, sensor=Encoder.bits(bits))
        err = np.abs(r.tracking_error[r.t >= 5.0]).max()
        assert res_ / 10 < err < res_, (bits, err, res_)
        floors.append(err)
    assert floors[1] < floors[0] / 2  # 4 × finer → smaller floor


def test_delay_error_floor_against_its_bound(paper: Robot) -> None:
    """Envelope: with d samples of delay the loop makes q(t − d h) track q_d(t), so
    q(t) ≈ q_d(t + d h): the delay adds |q̇_d| d h to the error floor of the undelayed
    sampled loop; on q_d = sin t (|q̇_d| ≤ 1 rad/s) that is d h."""
    h = 1e-3

    def floor(d: int) -> float:
        r = run(paper, t_final=8.0, sensor=Encoder(delay=d))
        return float(np.abs(r.tracking_error[r.t >= 5.0]).max())

    base = floor(0)
    for d in (1, 3):
        assert floor(d) - base == pytest.approx(d * h, rel=0.1), d


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: Actuator(delay=-1), r"delay must be a whole number of samples ≥ 0"),
        (lambda: Actuator(rate_limit=0.0), r"rate_limit must be > 0"),
        (lambda: Actuator(limits=[10.0, -1.0]), r"limits must be 'urdf', None or positive torques"),
        (lambda: Encoder(delay=1.5), r"delay must be a whole number of samples"),
        (lambda: Encoder.counts(0), r"counts_per_rev must be a positive integer"),
    ],
)
def test_bad_stage_parameters(make, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        make()


def test_counts_per_revolution() -> None:
    assert Encoder.counts(4096).resolution == pytest.approx(2 * np.pi / 4096)
    assert Encoder.counts(2**14).resolution == Encoder.bits(14).resolution


def test_actuator_delay_is_refused_in_continuous_mode(paper: Robot) -> None:
    with pytest.raises(ConfigError, match=r"acts per sample: use mode='sampled'"):
        simulate(paper, paper_case(2), t_final=0.1, actuator=Actuator(delay=1))
