"""``SimulationResult``: metrics against hand computations on a synthetic run, resampling, CSV
and dict round trips, and the refusal to overwrite files."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest

from armtrack import SimulationResult
from armtrack.errors import ConfigError, OverwriteError

# on one worker (`make test` distributes with --dist loadgroup, one test at a time otherwise):
# the run is simulated once (its module fixture), not once per worker
pytestmark = pytest.mark.xdist_group("result")

DT = 0.01
T_END = 10.0
RATE = 3.0  # 1/s, the decay of the synthetic tracking error
JOINTS = ("joint1", "joint2")


def _synthetic(t: np.ndarray | None = None) -> SimulationResult:
    """A run on a 0.01 s grid over [0, 10] s whose errors are known in closed form:

    z1(t) = (0.6, 0.8) e^(−3t)            (so ‖z1‖ = e^(−3t))
    q̇ − q̂̇ = (0.2 e^(−t), 0)
    τ(t) = (4 − t, −2)
    """
    if t is None:
        t = np.arange(round(T_END / DT) + 1) * DT
    decay = np.exp(-RATE * t)[:, None]
    q_ref = np.stack([np.sin(t), 1.25 - 1.25 * np.exp(-t)], axis=1)
    q = q_ref + decay * np.array([0.6, 0.8])
    v = np.stack([np.cos(t), 1.25 * np.exp(-t)], axis=1)
    v_hat = v - np.stack([0.2 * np.exp(-t), np.zeros_like(t)], axis=1)
    tau = np.stack([4.0 - t, np.full_like(t, -2.0)], axis=1)
    return SimulationResult(
        t=t,
        q=q,
        v=v,
        q_hat=q - 0.01,
        v_hat=v_hat,
        q_ref=q_ref,
        v_ref=v,
        a_ref=-q_ref,
        tau=tau,
        joint_names=JOINTS,
        info={"robot": "synthetic", "mode": "continuous"},
    )


@pytest.fixture(scope="module")
def result() -> SimulationResult:
    return _synthetic()


# ---------------------------------------------------------------------- metrics
def test_metrics_by_hand(result: SimulationResult) -> None:
    m = result.metrics(settle_time=5.0)
    t_win = np.arange(500, 1001) * DT  # the samples with t ≥ 5 s
    assert m.settle_time == 5.0
    assert m.max_tracking_error == pytest.approx(math.exp(-15.0), rel=1e-12)  # at t = 5 s
    assert m.rms_tracking_error == pytest.approx(math.sqrt(np.mean(np.exp(-6.0 * t_win))), rel=1e-12)
    assert m.max_velocity_error == pytest.approx(0.2 * math.exp(-5.0), rel=1e-12)
    # ‖z1‖ = e^(−3t) is a straight line of slope −3 in log scale
    assert m.convergence_rate == pytest.approx(RATE, rel=1e-9)
    # the fit runs from the peak (t = 0) to the last sample above the 1e-9 floor: e^(−3t) ≥ 1e-9
    # for t ≤ ln(1e9)/3 = 6.9078 s, so the last grid sample is t = 6.90 s
    assert m.fit_window[0] == 0.0
    assert m.fit_window[1] == pytest.approx(6.90, abs=1e-12)
    assert m.peak_torque == pytest.approx({"joint1": 6.0, "joint2": 2.0})  # |4 − 10| and |−2|


def test_metrics_dict_is_json_ready(result: SimulationResult) -> None:
    d = json.loads(json.dumps(result.metrics(settle_time=5.0).to_dict()))
    assert set(d) == {
        "settle_time",
        "max_tracking_error",
        "rms_tracking_error",
        "max_velocity_error",
        "convergence_rate",
        "fit_window",
        "peak_torque",
    }
    assert d["peak_torque"] == {"joint1": 6.0, "joint2": 2.0}


def test_convergence_rate_needs_ten_samples() -> None:
    short = _synthetic(np.arange(9) * DT)
    assert math.isnan(short.metrics(settle_time=0.0).convergence_rate)


def test_convergence_rate_leaves_a_residual_floor_out_of_the_fit(result: SimulationResult) -> None:
    """‖z1‖ = max(e^(−3t), 1e-4): a decay onto a floor (sampling, quantisation, mismatch).

    The run ends at the floor, 1e-4, so the fit stops where ‖z1‖ first drops to 3 · 1e-4:
    e^(−3t) > 3e-4 for t < ln(1/3e-4)/3 = 2.7039 s, last grid sample 2.70 s. On that window
    ‖z1‖ is the pure exponential, rate 3 (a line through the floor as well would give 0.68).
    """
    d = result.to_dict()
    t = np.asarray(d["t"])
    floor = np.maximum(np.exp(-RATE * t), 1e-4)[:, None] * np.array([0.6, 0.8])
    d["q"] = (np.asarray(d["q_ref"]) + floor).tolist()
    m = SimulationResult.from_dict(d).metrics(settle_time=5.0)
    assert m.fit_window[0] == 0.0
    assert m.fit_window[1] == pytest.approx(2.70, abs=1e-12)
    assert m.convergence_rate == pytest.approx(RATE, rel=1e-9)
    assert m.max_tracking_error == pytest.approx(1e-4, rel=1e-12)


def test_no_decay_no_rate(result: SimulationResult) -> None:
    d = result.to_dict()
    d["q"] = (np.asarray(d["q_ref"]) + 0.01).tolist()  # a constant error
    m = SimulationResult.from_dict(d).metrics()
    assert math.isnan(m.convergence_rate)
    assert m.max_tracking_error == pytest.approx(0.01 * math.sqrt(2), rel=1e-9)


def test_metrics_of_an_empty_window(result: SimulationResult) -> None:
    with pytest.raises(ConfigError, match="no samples"):
        result.window(20.0).metrics()


def test_from_dict_names_the_missing_series(result: SimulationResult) -> None:
    d = result.to_dict()
    del d["v_hat"], d["joint_names"]
    with pytest.raises(ConfigError, match=r"missing \['v_hat', 'joint_names'\]"):
        SimulationResult.from_dict(d)


def test_tracking_error_wraps_continuous_joints(result: SimulationResult) -> None:
    d = result.to_dict()
    d["q"] = (np.asarray(d["q"]) + np.array([2.0 * np.pi - 0.1, 0.0])).tolist()
    d["continuous_joints"] = [True, False]
    wrapped = SimulationResult.from_dict(d)
    expected = result.tracking_error + np.array([-0.1, 0.0])
    np.testing.assert_allclose(wrapped.tracking_error, expected, rtol=0, atol=1e-12)


# ---------------------------------------------------------------------- resample / window
def test_resample_takes_the_grid_samples(result: SimulationResult) -> None:
    coarse = result.resample(0.05)
    assert len(coarse.t) == 201
    np.testing.assert_allclose(coarse.t, np.arange(201) * 0.05, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(coarse.q, result.q[::5])
    np.testing.assert_array_equal(coarse.tau, result.tau[::5])
    assert coarse.joint_names == JOINTS and coarse.info == result.info


@pytest.mark.parametrize(
    ("dt", "match"), [(0.015, "not a multiple"), (0.0, "positive"), (-0.01, "positive"), ("0.01", "positive")]
)
def test_resample_refuses_bad_spacing(result: SimulationResult, dt: float, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        result.resample(dt)


def test_window(result: SimulationResult) -> None:
    w = result.window(2.0, 3.0)
    np.testing.assert_allclose(w.t, np.arange(200, 301) * DT, rtol=0, atol=1e-12)


# ---------------------------------------------------------------------- export
def test_csv_layout_and_values(result: SimulationResult, tmp_path: Path) -> None:
    path = result.to_csv(tmp_path / "run.csv")
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == [
        "t",
        "q[joint1]",
        "q_ref[joint1]",
        "v[joint1]",
        "v_hat[joint1]",
        "tau[joint1]",
        "q[joint2]",
        "q_ref[joint2]",
        "v[joint2]",
        "v_hat[joint2]",
        "tau[joint2]",
    ]
    table = np.array(rows[1:], dtype=float)
    assert table.shape == (1001, 11)
    expected = np.column_stack(
        [result.t] + [getattr(result, f)[:, j] for j in range(2) for f in ("q", "q_ref", "v", "v_hat", "tau")]
    )
    # written with 10 significant digits
    np.testing.assert_allclose(table, expected, rtol=1e-9, atol=1e-300)


def test_dict_round_trip_through_json(result: SimulationResult) -> None:
    back = SimulationResult.from_dict(json.loads(json.dumps(result.to_dict())))
    for name in ("t", "q", "v", "q_hat", "v_hat", "q_ref", "v_ref", "a_ref", "tau"):
        np.testing.assert_array_equal(getattr(back, name), getattr(result, name))
    assert back.joint_names == result.joint_names
    assert back.continuous_joints == result.continuous_joints
    assert back.info == result.info


def test_json_round_trip(result: SimulationResult, tmp_path: Path) -> None:
    path = result.to_json(tmp_path / "run.json")
    back = SimulationResult.from_dict(json.loads(path.read_text()))
    np.testing.assert_array_equal(back.q, result.q)


def test_result_is_immutable(result: SimulationResult) -> None:
    with pytest.raises(ValueError, match="read-only"):
        result.q[0, 0] = 1.0


@pytest.mark.parametrize("writer", ["to_csv", "to_json"])
def test_existing_file_is_not_overwritten(result: SimulationResult, tmp_path: Path, writer: str) -> None:
    path = tmp_path / "mine.txt"
    path.write_text("user data\n")
    with pytest.raises(OverwriteError, match="exists; pass overwrite=True"):
        getattr(result, writer)(path)
    assert path.read_text() == "user data\n"
    getattr(result, writer)(path, overwrite=True)
    assert path.read_text() != "user data\n"
