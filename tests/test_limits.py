"""Limits: runs too large to fit, tolerances that cannot end, a loop too stiff for the solver,
states and references outside the joint limits, and a metrics window without samples. Each
is refused (or warned about) before any work; no test here allocates or runs for long."""

from __future__ import annotations

import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate._ivp import dop853_coefficients

from armtrack import BacksteppingController, LinearVelocityObserver, Robot, simulate
from armtrack.cli import main
from armtrack.errors import ConfigError, DivergenceError, TrajectoryError
from armtrack.experiment import load_experiment
from armtrack.models import closed_form
from armtrack.simulation import StiffLoopWarning, _validate
from armtrack.simulation._validate import check_size
from armtrack.trajectories import Sinusoid, paper_case
from armtrack.trajectories.spec import check_position_limits

PI = math.pi


# ---------------------------------------------------------------------- sizes
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"t_final": 1e12}, r"t_final = 1e\+12 s recorded every 0.001 s is 1e\+15 samples, about 1.22e\+03 PiB; "
                            r"the limit is 4 GiB .*record less often \(output_dt ≥ .* s\) or shorten the run"),
        ({"t_final": 10.0, "output_dt": 1e-12}, r"recorded every 1e-12 s is 1e\+13 samples"),
        ({"t_final": 1e7, "mode": "sampled"}, r"t_final = 1e\+07 s at 1000 Hz is 1e\+10 sample periods, about 2.84 TiB;"
                                              r" the limit is 4 GiB .*lower the rate .* or shorten the run"),
        ({"t_final": 1.0, "mode": "sampled", "rate": 1e9}, r"at 1e\+09 Hz is 1e\+09 sample periods, about 291 GiB"),
        ({"t_final": 1e300}, r"t_final = 1e\+300 s recorded every"),
    ],
)  # fmt: skip
def test_runs_that_cannot_fit_are_refused_up_front(paper: Robot, kwargs: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        simulate(paper, paper_case(1), **kwargs)


@pytest.mark.parametrize(
    ("mode", "t_final", "rate", "output_dt", "advice"),
    [
        ("continuous", 1e5, None, None, r"t_final ≤ ([0-9.e+]+) s"),
        ("continuous", 1e5, None, None, r"output_dt ≥ ([0-9.e+]+) s"),
        ("sampled", 1e5, 1000.0, None, r"t_final ≤ ([0-9.e+]+) s"),
        ("sampled", 1e5, 1000.0, None, r"rate ≤ ([0-9.e+]+) Hz"),
    ],
)
def test_the_advice_of_a_size_refusal_is_accepted(paper, mode, t_final, rate, output_dt, advice) -> None:
    """Following the message (10 % inside the value it gives) makes a run that fits."""
    with pytest.raises(ConfigError, match=advice) as info:
        check_size(paper, mode, t_final, rate, output_dt)
    value = float(re.search(advice, str(info.value)).group(1))
    if "t_final" in advice:
        check_size(paper, mode, 0.9 * value, rate, output_dt)
    elif "output_dt" in advice:
        check_size(paper, mode, t_final, rate, 1.1 * value)
    else:
        check_size(paper, mode, t_final, 0.9 * value, output_dt)


def test_toml_duration_of_1e300_is_refused_before_any_grid(tmp_path: Path) -> None:
    path = tmp_path / "exp.toml"
    path.write_text('[robot]\nexample = "paper_arm"\n[trajectory]\nfamily = "paper1"\n[simulation]\nt_final = 1e300\n')
    with pytest.raises(ConfigError, match=r"exp.toml: t_final = 1e\+300 s recorded every 0.001 s .* limit is 4 GiB"):
        load_experiment(path)


@pytest.mark.parametrize(
    "argv",
    [
        ["track", "--robot", "paper_arm", "--trajectory", "paper1", "--t-final", "1e12"],
        ["track", "--robot", "paper_arm", "--trajectory", "paper1", "--mode", "sampled", "--rate", "1e9",
         "--t-final", "1"],
        ["paper", "--t-final", "1e12"],
        ["paper", "--mode", "sampled", "--rate", "1e9", "--t-final", "10"],
    ],
)  # fmt: skip
def test_cli_refuses_oversized_runs_and_writes_nothing(tmp_path: Path, capsys, argv: list[str]) -> None:
    out = tmp_path / "out"
    assert main([*argv, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert re.search(r"error: .*sample(s| periods), about .*; the limit is 4 GiB", err), err
    assert not out.exists()


# ---------------------------------------------------------------------- tolerances
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"rtol": float("nan")}, r"rtol must be a positive relative tolerance of the solver, a finite number; got nan"),
        ({"rtol": float("inf")}, r"rtol must be .*a finite number; got inf"),
        ({"rtol": 0.0}, r"rtol must be a positive relative tolerance of the solver, got 0"),
        ({"rtol": -1e-6}, r"rtol must be a positive .*got -1e-06"),
        ({"atol": float("nan")}, r"atol must be the solver's absolute tolerance, a finite number; got nan"),
        ({"atol": -1.0}, r"atol must be ≥ 0, got -1"),
        ({"rtol": "1e-9"}, r"rtol must be .*\(a number\), got str '1e-9'"),
    ],
)
def test_tolerances_that_cannot_end_are_refused(paper: Robot, kwargs: dict, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        simulate(paper, paper_case(1), t_final=0.05, **kwargs)


# ---------------------------------------------------------------------- stiffness
def test_dop853_stability_bound_from_its_tableau() -> None:
    """|R(−x)| ≤ 1 for 0 < x ≤ 6.39, R(z) = 1 + z bᵀ (I − zA)⁻¹ 1 from scipy's coefficients."""
    A, b = dop853_coefficients.A[:12, :12], dop853_coefficients.B

    def R(z: float) -> float:
        return float(1 + z * b @ np.linalg.solve(np.eye(12) - z * A, np.ones(12)))

    xs = np.linspace(0.1, 8.0, 7901)
    first_unstable = xs[np.argmax([abs(R(-x)) > 1 for x in xs])]
    assert first_unstable == pytest.approx(_validate.DOP853_STABILITY, abs=0.01)


def _paper_loop_rho(K1: float, L_d: float, Lambda1: float = 2.0) -> float:
    """Largest |eigenvalue| of the paper arm's loop (eqs. 1, 14, 15) at t = 0, q = q̇ = q̂ = 0,
    Case 1, from the closed form and central differences: an implementation independent of
    armtrack's simulator."""
    qd, vd, ad = np.zeros(2), np.full(2, 1.25), np.full(2, -1.25)  # q_d = 1.25 − 1.25 e^(−t) at t = 0

    def f(y: np.ndarray) -> np.ndarray:
        q, v, qh = y[:2], y[2:4], y[4:]
        vh = vd + L_d * (q - qh)
        z1 = q - qd
        vr = vd - Lambda1 * z1
        M = closed_form.mass_matrix(q)
        tau = M @ ad + closed_form.coriolis_matrix(q, vh) @ vr - z1 - K1 * (vh - vr) + closed_form.gravity(q)
        return np.concatenate([v, closed_form.forward_dynamics(q, v, tau), vh])

    y0 = np.zeros(6)
    J = np.empty((6, 6))
    for i in range(6):
        e = np.zeros(6)
        e[i] = 1e-6
        J[:, i] = (f(y0 + e) - f(y0 - e)) / 2e-6
    return float(np.max(np.abs(np.linalg.eigvals(J))))


def test_a_stiff_loop_is_warned_about_before_the_run_with_its_cost(paper: Robot) -> None:
    ctrl, obs = BacksteppingController(paper, K1=1e6), LinearVelocityObserver(paper, L_d=1e6)
    with warnings.catch_warnings():
        warnings.simplefilter("error", StiffLoopWarning)  # stop at the warning: the run would take an hour
        with pytest.raises(StiffLoopWarning, match=r"the closed loop is stiff: its fastest mode is") as info:
            simulate(paper, paper_case(1), ctrl, obs, t_final=10.0)
    message = str(info.value)
    rho = float(re.search(r"fastest mode is ([0-9.e+]+) 1/s", message).group(1))
    assert rho == pytest.approx(_paper_loop_rho(1e6, 1e6), rel=5e-3)
    steps = float(re.search(r"at least ([0-9.e+]+) steps for t_final = 10 s", message).group(1))
    assert steps == pytest.approx(10.0 * rho / 6.39, rel=0.05)
    assert re.search(r"\(about [0-9.e+]+ (s|min|h) on this machine\)", message)
    assert "Lower the gains (K1, L_d)" in message


def test_the_stiffness_warning_sees_the_plants_friction(paper: Robot) -> None:
    """The check linearises the loop's own right-hand side, plant included: steep smooth
    Coulomb friction (f_c / v_s = 3e4 N·m·s/rad) makes the paper gains' loop stiff, with its
    fastest mode at (f_c / v_s + b) / λ_min(M(q0)) (closed-form M; the gains add < 1 %)."""
    from armtrack.parts.plants import PinocchioPlant

    fc, vs, b = 3.0, 1e-4, 0.1
    plant = PinocchioPlant(paper, damping=b, friction=fc, friction_velocity=vs)
    with warnings.catch_warnings():
        warnings.simplefilter("error", StiffLoopWarning)
        simulate(paper, paper_case(2), t_final=0.01)  # the ideal plant: not stiff
        with pytest.raises(StiffLoopWarning, match=r"the closed loop is stiff") as info:
            simulate(paper, paper_case(2), t_final=10.0, plant=plant)
    rho = float(re.search(r"fastest mode is ([0-9.e+]+) 1/s", str(info.value)).group(1))
    m_min = float(np.linalg.eigvalsh(closed_form.mass_matrix(np.zeros(2), closed_form.PAPER_PARAMS)).min())
    assert rho == pytest.approx((fc / vs + b) / m_min, rel=0.01)


def test_the_paper_gains_are_not_stiff(paper: Robot) -> None:
    assert 10.0 * _paper_loop_rho(30.0, 30.0) / 6.39 < _validate.STIFF_STEPS
    with warnings.catch_warnings():
        warnings.simplefilter("error", StiffLoopWarning)
        simulate(paper, paper_case(1), t_final=0.05)


# ---------------------------------------------------------------------- joint limits
def test_simulate_refuses_q0_outside_the_limits(paper: Robot) -> None:
    with pytest.raises(ConfigError, match=r"q0: joint 'joint1' starts at 4 rad, outside its limits \[-3.14159, "
                                          r"3.14159\] rad; .*or pass check_limits=False"):  # fmt: skip
        simulate(paper, paper_case(1), t_final=0.05, q0=[4.0, 0.0])


def test_simulate_refuses_a_reference_leaving_the_limits(paper: Robot) -> None:
    """q_d = 3 + sin(t) passes π at t* = asin(π − 3) ≈ 0.1420 s."""
    traj = Sinusoid(offset=[3.0, 0.0], amplitude=[1.0, 0.0], frequency=1 / (2 * PI))
    t_star = math.asin(PI - 3.0)
    with pytest.raises(ConfigError, match=r"leaves the position limits of joint 'joint1'.*at t = 0.14\d* s, upper "
                                          r"limit 3.14159 rad.*or pass check_limits=False") as info:  # fmt: skip
        simulate(paper, traj, t_final=1.0, q0=[3.0, 0.0])
    t_hit = float(re.search(r"at t = ([0-9.]+) s", str(info.value)).group(1))
    assert t_star <= t_hit <= t_star + 1e-3  # the first 1 ms grid point past the crossing


def test_simulate_refuses_a_reference_above_the_velocity_limits(paper: Robot) -> None:
    """|q̇_d| = 2π·2·1 = 12.6 rad/s > 10 rad/s (the URDF's velocity limit) at t = 0."""
    traj = Sinusoid(offset=[0.0, 0.0], amplitude=[1.0, 0.0], frequency=2.0)
    with pytest.raises(ConfigError, match=r"exceeds the velocity limit of joint 'joint1': \|q̇_d\| = 12.566\d* rad/s "
                                          r"at t = 0 s > 10 rad/s"):  # fmt: skip
        simulate(paper, traj, t_final=0.05)


def test_check_limits_false_simulates_outside_them_on_purpose(paper: Robot) -> None:
    traj = Sinusoid(offset=[3.0, 0.0], amplitude=[1.0, 0.0], frequency=1 / (2 * PI))
    res = simulate(paper, traj, t_final=0.2, q0=[4.0, 0.0], mode="sampled", check_limits=False)
    assert res.q[0, 0] == 4.0
    np.testing.assert_allclose(res.q_ref[:, 0], 3.0 + np.sin(res.t), atol=1e-12)
    assert res.q_ref[:, 0].max() > PI


def test_limit_check_of_a_long_reference_runs_in_chunks(paper: Robot) -> None:
    """Over 400 s (400 001 grid times, evaluated 100 000 at a time) the crossing of
    q_d = 3 + 0.2 sin(2π t / 2000) through π is found at t* = 2000 asin((π − 3)/0.2) / (2π)."""
    traj = Sinusoid(offset=[3.0, 0.0], amplitude=[0.2, 0.0], frequency=1 / 2000)
    t_star = 2000 * math.asin((PI - 3.0) / 0.2) / (2 * PI)
    with pytest.raises(ConfigError, match=r"leaves the position limits") as info:
        check_position_limits(traj, paper, 0.0, 400.0)
    t_hit = float(re.search(r"at t = ([0-9.]+) s", str(info.value)).group(1))
    assert t_hit == pytest.approx(t_star, abs=0.05)  # the message prints 4 significant digits


# ---------------------------------------------------------------------- metrics window
@pytest.fixture(scope="module")
def short_run(paper: Robot):
    return simulate(paper, paper_case(1), t_final=0.05, mode="sampled")


def test_metrics_refuse_a_window_after_the_run(short_run) -> None:
    with pytest.raises(ConfigError, match=r"metrics: the window t ≥ settle_time = 5 s holds no sample: the run ends at "
                                          r"t = 0.05 s; pass settle_time ≤ 0.05"):  # fmt: skip
        short_run.metrics(settle_time=5.0)
    for bad in ("5", True, float("nan")):
        with pytest.raises(ConfigError, match=r"settle_time must be the start of the metrics window in s"):
            short_run.metrics(settle_time=bad)


def test_metrics_window_holding_the_last_sample(short_run) -> None:
    m = short_run.metrics(settle_time=0.05)
    z_last = float(np.linalg.norm(short_run.q[-1] - short_run.q_ref[-1]))
    assert m.max_tracking_error == m.rms_tracking_error == pytest.approx(z_last, rel=1e-12)


def test_metrics_of_a_diverged_partial_run_are_nan_in_the_window(paper: Robot) -> None:
    with pytest.raises(DivergenceError) as info:
        simulate(paper, paper_case(1), t_final=1.0, mode="sampled", velocity_bound=1e-3, check_stability=False)
    m = info.value.partial.metrics(settle_time=0.5)
    assert math.isnan(m.max_tracking_error) and math.isnan(m.rms_tracking_error)


@pytest.mark.parametrize("check", [True, False])
def test_a_reference_with_nan_inside_the_run_is_refused_in_sampled_mode(paper: Robot, check: bool) -> None:
    """The sampled run's own grid is checked to be finite before the run, with or without the
    limit checks (a NaN at t = 5 s, between the probes)."""

    class Holed(Sinusoid):
        def _at(self, t):
            q, v, a = super()._at(t)
            if np.ndim(t) and np.size(t) > 200:  # the full grid, not the probes
                q[5000] = np.nan
            return q, v, a

    with pytest.raises(TrajectoryError, match=r"returns q_d\[0\] = nan at t = 5 s; a reference must be finite"):
        simulate(paper, Holed(offset=[0.0, 0.0], amplitude=0.1, frequency=0.2), mode="sampled", t_final=10.0,
                 check_stability=False, check_limits=check)  # fmt: skip
