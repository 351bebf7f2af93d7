"""``armtrack excite`` and the ``fourier`` trajectory family (issue 20, §1): the series starts and
ends at rest, keeps its limits (checked here on a fine grid, independently of the design's own
grid), improves the condition number over its random start, and plays in ``run``/``track``."""

from __future__ import annotations

import json

import numpy as np
import pytest

from armtrack.cli import main
from armtrack.errors import ConfigError, TrajectoryError
from armtrack.identify.excitation import ExcitationSettings, design_excitation
from armtrack.identify.regressor import ModelTerms
from armtrack.trajectories import FourierSeries
from armtrack.trajectories.spec import build_trajectory

SETTINGS = ExcitationSettings(duration=10.0, harmonics=3, base_frequency=0.2, iterations=25, amplitude=0.8,
                              terms=ModelTerms(friction_velocity=0.01))  # fmt: skip


@pytest.fixture(scope="module")
def designed(paper):
    return design_excitation(paper, SETTINGS)


def test_series_derivatives_are_those_of_its_positions():
    """q̇ and q̈ of FourierSeries against central differences of its own q (an independent check)."""
    k = np.arange(1, 4)
    a, b = np.array([[0.3, -0.1, 0.0]]), np.array([[0.2, 0.1, 0.0]])
    a[0, 2], b[0, 2] = -(a[0, :2] @ k[:2]) / 3, -(b[0, :2] @ k[:2] ** 2) / 9
    s = FourierSeries(np.array([0.5]), a, b, 0.3, periods=2)
    t = np.linspace(0.2, 6.0, 400)
    h = 1e-5
    qp, qm, (q, v, acc) = s.evaluate_many(t + h)[0], s.evaluate_many(t - h)[0], s.evaluate_many(t)
    assert np.allclose((qp - qm) / (2 * h), v, atol=1e-8)
    assert np.allclose((qp - 2 * q + qm) / h**2, acc, atol=1e-4)
    assert s.velocity_bound(0, s.duration) >= np.abs(v).max()
    q0, v0, a0 = s.evaluate(0.0)
    qT, vT, aT = s.evaluate(s.duration)
    assert np.allclose(q0, 0.5) and np.allclose(qT, 0.5) and np.allclose([v0, a0, vT, aT], 0.0, atol=1e-12)
    q_after, v_after, _ = s.evaluate(s.duration + 3.0)
    assert np.allclose(q_after, 0.5) and v_after == 0.0


def test_not_at_rest_is_refused():
    with pytest.raises(TrajectoryError, match="do not start at rest"):
        FourierSeries(np.zeros(1), [[0.1, 0.0]], [[0.0, 0.0]], 0.2)


def test_design_keeps_the_limits_and_starts_and_ends_at_rest(paper, designed):
    series, report = designed
    assert series.duration == pytest.approx(10.0) and series.periods == 2
    t = np.arange(0.0, series.duration, 1e-3)
    w = 2 * np.pi * series.base_frequency * np.arange(1, 4)
    # plain numpy evaluation of the written law
    q = series.start + np.sin(np.outer(t, w)) @ series.a.T + (np.cos(np.outer(t, w)) - 1) @ series.b.T
    v = (np.cos(np.outer(t, w)) * w) @ series.a.T - (np.sin(np.outer(t, w)) * w) @ series.b.T
    acc = -(np.sin(np.outer(t, w)) * w**2) @ series.a.T - (np.cos(np.outer(t, w)) * w**2) @ series.b.T
    lo, hi = paper.position_limits
    assert np.all(q >= np.maximum(lo + 0.1, series.start - 0.8) - 1e-9)
    assert np.all(q <= np.minimum(hi - 0.1, series.start + 0.8) + 1e-9)
    assert np.all(np.abs(v) <= 0.5 * paper.velocity_limits + 1e-9)
    assert np.all(np.abs(acc) <= 3.0 + 1e-9)
    assert np.allclose(v[0], 0.0, atol=1e-12) and np.allclose(acc[0], 0.0, atol=1e-12)
    tau = np.stack([paper.inverse_dynamics(qq, vv, aa) for qq, vv, aa in zip(q[::50], v[::50], acc[::50], strict=True)])
    assert np.all(np.abs(tau) <= 0.5 * paper.effort_limits + 1e-9)
    assert report["condition_number"] < report["initial_condition_number"]
    assert report["limits"]["velocity_fraction"] == 0.5 and report["base_parameters"] == 11


def test_bad_excitation_settings(paper):
    with pytest.raises(ConfigError, match="shorter than one period"):
        ExcitationSettings(duration=2.0, base_frequency=0.1)
    with pytest.raises(ConfigError, match="starts at 4 rad, not inside its limits"):
        design_excitation(paper, ExcitationSettings(start=(4.0, 0.0), iterations=1))


def test_excite_cli_writes_a_trajectory_that_run_and_track_play(tmp_path, paper):
    out = tmp_path / "ex"
    args = ["excite", "--robot", "paper_arm", "--duration", "5", "--harmonics", "2", "--base-frequency", "0.4",
            "--iterations", "10", "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    for name in ("excitation.json", "experiment.toml", "drive.toml", "excitation.png"):
        assert (out / name).is_file()
    assert main(args) == 2  # nothing replaced without --force
    data = json.loads((out / "excitation.json").read_text())
    assert data["format"] == "armtrack-fourier" and data["design"]["condition_number"] > 0
    traj = build_trajectory("fourier", {"file": str(out / "excitation.json")}, paper)
    assert isinstance(traj, FourierSeries) and traj.duration == pytest.approx(5.0)
    assert main(["run", str(out / "experiment.toml")]) == 0
    assert (out / "run" / "trajectory.csv").is_file()
    assert main(["track", "--robot", "paper_arm", "--trajectory", f"fourier:file={out / 'excitation.json'}",
                 "--mode", "sampled", "--t-final", "2", "--out", str(tmp_path / "track")]) == 0  # fmt: skip
