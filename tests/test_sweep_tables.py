"""``to_pandas`` / ``to_parquet`` of single and batch results: layouts, joint names, round trips."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from armtrack import BacksteppingController, LinearVelocityObserver, Robot, simulate
from armtrack.errors import ConfigError, OverwriteError
from armtrack.gains import GainSet
from armtrack.io.tables import TABLE_SERIES
from armtrack.simulation import simulate_batch
from armtrack.trajectories import paper_case

# on one worker (`make test` distributes with --dist loadgroup, one test at a time otherwise):
# the sweep runs once (its module fixtures), not once per worker
pytestmark = pytest.mark.xdist_group("sweep_tables")


@pytest.fixture(scope="module")
def arm() -> Robot:
    return Robot.paper_arm()


@pytest.fixture(scope="module")
def single(arm):
    traj = paper_case(2)
    ctrl, obs = BacksteppingController(arm, 2.0, 30.0), LinearVelocityObserver(arm, 30.0)
    return simulate(arm, traj, ctrl, obs, t_final=0.2, mode="sampled", rate=500.0, q0=[0.1, -0.1])


def test_wide_layout_has_one_column_per_series_and_joint(single, arm):
    frame = single.to_pandas()
    want = ["t"] + [f"{s}[{j}]" for s in TABLE_SERIES for j in arm.joint_names]
    assert list(frame.columns) == want and len(frame) == len(single.t) == 101
    np.testing.assert_array_equal(frame["t"], single.t)
    np.testing.assert_array_equal(frame[f"tau[{arm.joint_names[1]}]"], single.tau[:, 1])
    np.testing.assert_array_equal(frame[f"q_ref[{arm.joint_names[0]}]"], single.q_ref[:, 0])


def test_long_layout_has_one_row_per_sample_and_joint(single, arm):
    frame = single.to_pandas("long")
    assert list(frame.columns) == ["t", "joint", *TABLE_SERIES]
    assert len(frame) == len(single.t) * arm.nv
    j = arm.joint_names[1]
    part = frame[frame["joint"] == j]
    np.testing.assert_array_equal(part["q"], single.q[:, 1])
    np.testing.assert_array_equal(part["v_hat"], single.v_hat[:, 1])
    # the wide and long layouts hold the same numbers
    wide = single.to_pandas()
    np.testing.assert_array_equal(part["tau"].to_numpy(), wide[f"tau[{j}]"].to_numpy())


def test_parquet_round_trip_and_no_silent_overwrite(single, tmp_path):
    path = single.to_parquet(tmp_path / "run.parquet")
    pd.testing.assert_frame_equal(pd.read_parquet(path), single.to_pandas(), check_exact=True)
    with pytest.raises(OverwriteError, match=r"run.parquet exists; pass overwrite=True"):
        single.to_parquet(path)
    single.to_parquet(path, layout="long", overwrite=True)
    assert len(pd.read_parquet(path)) == 2 * len(single.t)
    with pytest.raises(ConfigError, match=r"layout must be one of wide, long, got 'tall'"):
        single.to_pandas("tall")


def test_batch_table_stops_each_run_at_its_divergence(arm, tmp_path):
    traj = paper_case(2)
    gains = [GainSet(2.0, 30.0, 30.0), GainSet(2.0, 3000.0, 30.0)]  # the second diverges at 100 Hz
    res = simulate_batch(arm, traj, gains=gains, q0s=np.zeros((2, 2)), t_final=1.0, rate=100.0)
    assert res.diverged.tolist() == [False, True]
    frame = res.to_pandas()
    assert frame.columns[0] == "run"
    counts = frame.groupby("run").size()
    assert counts.tolist() == [int(res.n_samples[0]), int(res.n_samples[1])]
    np.testing.assert_array_equal(frame.loc[frame["run"] == 1, f"q[{arm.joint_names[0]}]"], res.run(1).q[:, 0])
    long = res.to_pandas("long")
    assert len(long) == int(res.n_samples.sum()) * arm.nv
    path = res.to_parquet(tmp_path / "batch.parquet")
    pd.testing.assert_frame_equal(pd.read_parquet(path), frame, check_exact=True)
