"""Any sample rate (issue 23): rates whose period does not divide the CSV's 0.01 s (125, 250,
1236 Hz) run in ``track``, ``run`` and ``sweep``; trajectory.csv is then written every m-th
sample, m the whole number of periods nearest to 0.01 s, with the spacing in summary.json; the
files of rates that divide 0.01 s are as before (rows on the exact 0.01 s grid)."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from armtrack import Robot, simulate
from armtrack.cli import main
from armtrack.io.formats import CSV_DT, spacing, stride
from armtrack.trajectories import paper_case


def _csv(path: Path) -> tuple[list[str], np.ndarray]:
    with path.open() as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


@pytest.mark.parametrize(
    ("rate", "every"),
    [(125.0, 1), (250.0, 2), (1236.0, 12), (333.0, 3), (150.0, 1), (1000.0, None), (100.0, None), (2000.0, None)],
)
def test_the_nearest_grid(rate: float, every: int | None) -> None:
    # m minimises |m/rate − 0.01| over whole m ≥ 1 (ties to the finer grid), independent brute force
    assert stride(CSV_DT, rate) == every
    if every is not None:
        best = min(range(1, 100), key=lambda m: (abs(m / rate - CSV_DT), m))
        assert every == best and spacing(CSV_DT, rate) == every / rate
    else:
        assert spacing(CSV_DT, rate) == CSV_DT
    assert stride(CSV_DT, None) is None and spacing(0.05, None) == 0.05


@pytest.mark.parametrize(("rate", "every"), [(125, 1), (250, 2), (1236, 12)])
def test_track_runs_at_a_rate_that_does_not_divide_the_csv_spacing(tmp_path: Path, capsys, rate: int, every) -> None:
    out = tmp_path / f"r{rate}"
    args = ["-q", "track", "--robot", "paper_arm", "--trajectory", "paper2", "--mode", "sampled",
            "--rate", str(rate), "--t-final", "1", "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    summary = json.loads((out / "summary.json").read_text())
    sim = summary["settings"]["simulation"]
    assert sim["rate"] == rate and sim["csv_every_samples"] == every and sim["csv_dt"] == every / rate
    _, rows = _csv(out / "trajectory.csv")
    n = round(1.0 * rate)  # samples 0 … n
    np.testing.assert_allclose(rows[:, 0], np.arange(0, n + 1, every) / rate, rtol=0, atol=1e-9)
    # the rows are the run's own samples: the same numbers as simulate() at those samples
    paper = Robot.paper_arm()
    res = simulate(paper, paper_case(2), t_final=1.0, mode="sampled", rate=float(rate))
    np.testing.assert_allclose(rows[:, 1], res.q[::every, 0], rtol=1e-9, atol=1e-12)


def test_a_dividing_rate_keeps_its_rows(tmp_path: Path) -> None:
    out = tmp_path / "r500"
    assert main(["-q", "track", "--robot", "paper_arm", "--trajectory", "paper2", "--mode", "sampled",
                 "--rate", "500", "--t-final", "1", "--out", str(out)]) == 0  # fmt: skip
    sim = json.loads((out / "summary.json").read_text())["settings"]["simulation"]
    assert sim["csv_dt"] == 0.01 and sim["csv_every_samples"] is None
    _, rows = _csv(out / "trajectory.csv")
    np.testing.assert_allclose(rows[:, 0], np.arange(101) * 0.01, rtol=0, atol=1e-12)


def test_run_reads_a_file_at_125_hz(tmp_path: Path) -> None:
    path = tmp_path / "exp.toml"
    path.write_text(
        '[robot]\nexample = "paper_arm"\n[trajectory]\nfamily = "paper1"\n'
        '[simulation]\nmode = "sampled"\nrate = 125\nt_final = 2.0\n[output]\ndir = "out"\n'
    )
    assert main(["-q", "run", str(path)]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["settings"]["simulation"]["csv_dt"] == 0.008
    _, rows = _csv(tmp_path / "out" / "trajectory.csv")
    assert len(rows) == 251 and rows[-1, 0] == pytest.approx(2.0)


def test_a_duration_that_is_not_whole_periods_ends_on_the_nearest_sample(tmp_path: Path, capsys) -> None:
    # 0.2 s at 1236 Hz is 247.2 periods: the run ends at 247/1236 s (the sampled-loop check's rate)
    out = tmp_path / "x"
    code = main(["track", "--robot", "paper_arm", "--trajectory", "paper2", "--mode", "sampled",
                 "--rate", "1236", "--t-final", "0.2", "--out", str(out)])  # fmt: skip
    assert code == 0
    printed = capsys.readouterr()
    assert "t_final = 0.2 s ends on the nearest sample, 0.199838188" in printed.out + printed.err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["settings"]["simulation"]["t_final"] == pytest.approx(247 / 1236, rel=1e-12)
    _, rows = _csv(out / "trajectory.csv")  # every 12th sample (12/1236 s, nearest to 0.01 s) up to the end
    assert np.allclose(np.diff(rows[:, 0]), 12 / 1236) and rows[-1, 0] == pytest.approx(240 / 1236, rel=1e-9)


def test_a_duration_far_from_whole_periods_is_refused(tmp_path: Path, capsys) -> None:
    code = main(["track", "--robot", "paper_arm", "--trajectory", "paper2", "--mode", "sampled", "--rate", "10",
                 "--t-final", "0.25", "--out", str(tmp_path / "x")])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err
    assert "t_final = 0.25 s is not a whole number of sample periods 1/10 s" in err and "choose t_final = k/10 s" in err


def test_sweep_over_rates_that_do_not_divide_record_dt(tmp_path: Path) -> None:
    study = tmp_path / "study.toml"
    study.write_text(
        '[robot]\nexample = "paper_arm"\n[trajectory]\nfamily = "paper2"\n[initial_state]\nq0 = "neutral"\n'
        '[simulation]\nmode = "sampled"\nt_final = 1.0\nsettle_time = 0.5\n'
        '[sweep]\nrecord_dt = 0.01\nchunk = 2\n[sweep.axes]\n"simulation.rate" = [125, 250, 1236, 1000]\n'
        '"gains.K1" = [20.0, 30.0]\n'
    )
    out = tmp_path / "out"
    assert main(["-q", "sweep", str(study), "--out", str(out), "--workers", "1"]) == 0
    table = pd.read_parquet(out / "results.parquet")
    assert len(table) == 8 and set(table["status"]) == {"ok"}
    # a row's metrics are those of a plain simulate() of the run, on the rows m samples apart
    paper = Robot.paper_arm()
    from armtrack import BacksteppingController, LinearVelocityObserver

    for rate in (125.0, 1236.0):
        row = table[(table["simulation.rate"] == rate) & (table["gains.K1"] == 30.0)].iloc[0]
        res = simulate(paper, paper_case(2), BacksteppingController(paper, K1=30.0), LinearVelocityObserver(paper),
                       t_final=1.0, mode="sampled", rate=rate)  # fmt: skip
        m = res.thinned(0.01, rate).metrics(0.5)
        assert row["max_tracking_error"] == pytest.approx(m.max_tracking_error, rel=1e-9)
        assert math.isfinite(row["rms_tracking_error"])
