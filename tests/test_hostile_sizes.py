"""Sizes a user gives that cannot fit (issue 22, classes 7 and 8): sensor and actuator delays of
1e9 or 2**31 samples, 10**6 RK4 substeps, ``output_dt`` inf, 1e300 or NaN, a ``Tracker`` of
2e4 s, a ``simulate_batch`` of 10**6 runs, compare delays longer than its runs, and worker
counts beyond the tasks or the memory.

Each is refused with armtrack's error naming the size, the limit and what would fit, before
anything of that size is made: the peak of Python's allocations during the refusal
(``tracemalloc``) stays far below the size asked, and the compiled extension (which allocates
the delay lines up front) is never reached. (The sweep's own sizes are in
``test_hostile_sweep.py``.)
"""

from __future__ import annotations

import re
import tracemalloc

import numpy as np
import pytest

from armtrack import Encoder, simulate, simulate_batch
from armtrack.cli import main
from armtrack.errors import ConfigError
from armtrack.online import Tracker
from armtrack.parts.actuators.actuator import Actuator
from armtrack.simulation.executors import DaskExecutor, LocalExecutor, worker_count
from armtrack.trajectories import paper_case

#: far below every size refused here (the smallest, a delay line of 1e9 samples, is 16 GB)
PEAK = 64 * 2**20


def _refused(call, error, match):
    """``call()`` raises ``error`` matching ``match``; the peak of Python's allocations meanwhile."""
    tracemalloc.start()
    try:
        with pytest.raises(error, match=match):
            call()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


# ---------------------------------------------------------------------- class 7: the compiled path
STAGES = {
    "Encoder(delay=1e9)": (
        {"sensor": Encoder(delay=10**9)},
        r"Encoder\(delay=1000000000\): a delay of 1e\+09 samples .* is longer than the run \(1000 sample periods, "
        r"t_final = 1 s\).*a delay of at most 1000 samples fits",
    ),
    "Actuator(delay=2**31)": (
        {"actuator": Actuator(delay=2**31)},
        r"Actuator\(delay=2147483648\): a delay of 2\.147e\+09 samples .* at most 1000 samples fits",
    ),
    "substeps=10**6": (
        {"substeps": 10**6},
        r"substeps = 1000000: 1000 periods × 1000000 RK4 steps of the plant is 1e\+09 steps|"
        r"substeps = 1000000: .* more than the 2e\+09",
    ),
    "output_dt=inf": ({"output_dt": float("inf")}, r"output_dt must be a positive number of seconds ≤ t_final, .*inf"),
    "output_dt=1e300": ({"output_dt": 1e300}, r"output_dt = 1e\+300 s must be a multiple of the sample period"),
    "output_dt=nan": ({"output_dt": float("nan")}, r"output_dt must be a positive number of seconds ≤ t_final, .*nan"),
}


@pytest.mark.parametrize("case", list(STAGES))
@pytest.mark.parametrize("compiled", [True, False])
def test_a_stage_or_grid_that_cannot_fit_is_refused_before_the_loop(paper, monkeypatch, case, compiled):
    kwargs, match = STAGES[case]
    if case == "substeps=10**6":  # 1e9 steps fit the limit at 1 s; 3 s of 1000 Hz is 3e9
        kwargs, match = (
            {"substeps": 10**6, "t_final": 3.0},
            (
                r"substeps = 1000000: 3000 periods × 1000000 RK4 steps of the plant is 3e\+09 steps, more than the "
                r"2e\+09 one call may take .*: at most substeps = 666666 fit"
            ),
        )
    kwargs = {"t_final": 1.0, **kwargs}

    def call():
        simulate(paper, paper_case(1), mode="sampled", rate=1000.0, check_stability=False, **kwargs)

    if not compiled:
        monkeypatch.setenv("ARMTRACK_NO_NATIVE", "1")
    peak = _refused(call, ConfigError, match)
    assert peak < PEAK


def test_a_delay_within_a_run_too_long_to_hold_is_refused_by_the_runs_estimate(paper):
    """A 1e9-sample delay in a run of 2e9 samples (2000 s at 1 MHz): the run's own length allows
    the delay, but 2e9 periods of state (2 × 2 × 8 bytes and more per period, hundreds of GiB)
    do not fit the 4 GiB limit: simulate's one estimate refuses it, naming the rate and the
    t_final that fit."""
    peak = _refused(
        lambda: simulate(
            paper,
            paper_case(1),
            mode="sampled",
            rate=1e6,
            t_final=2000.0,
            output_dt=1.0,
            check_stability=False,
            sensor=Encoder(delay=10**9),
        ),
        ConfigError,
        r"t_final = 2000 s at 1e\+06 Hz is 2e\+09 sample periods, about \d+ GiB; the limit is 4 GiB .*: lower the "
        r"rate \(rate ≤ .* Hz\) or shorten the run \(t_final ≤ .* s\)",
    )
    assert peak < PEAK


# ---------------------------------------------------------------------- class 8: sizes of runs
def _numbers(text: str, pattern: str) -> list[float]:
    found = re.search(pattern, text)
    assert found, text
    return [float(x) for x in found.groups()]


def test_a_tracker_too_long_to_record_is_refused_at_once(paper):
    """2e4 s at 1 kHz is 2e7 periods; the duration said to fit holds the limit's share of them."""
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError, match=r"^Tracker: duration = 20000 s at 1000 Hz is 2e\+07 sample periods") as e:
            Tracker(paper, paper_case(1), rate=1000.0, duration=2e4)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < PEAK  # the 2e7 samples of every signal (GiBs) were not allocated
    need, limit, fits = _numbers(
        str(e.value), r"about ([\d.]+) GiB; the limit is ([\d.]+) GiB.*duration ≤ ([\d.e+]+) s"
    )
    assert need > limit
    assert fits == pytest.approx(2e4 * limit / need, rel=0.01)


def test_a_batch_too_large_to_record_is_refused_before_its_runs_are_built(paper):
    """10**6 runs of 10 s recorded at 1 kHz (10001 samples each): refused from the counts, before
    the 10**6 runs' states, controllers and observers are built, naming how many runs fit."""
    n = 10**6
    q0s = np.broadcast_to(np.zeros((1, 2)), (n, 2))  # a view: the N initial states are not copied
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError, match=r"recording 1000000 runs × 10001 samples × 2 joints needs") as e:
            simulate_batch(paper, paper_case(1), q0s=q0s, t_final=10.0)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < PEAK
    need, limit, fits = _numbers(str(e.value), r"needs ([\d.]+) GiB \(limit ([\d.]+) GiB\).* or at most (\d+) runs")
    assert fits == pytest.approx(n * limit / need, rel=0.01)  # the limit's share of the 10**6 runs


def test_compare_delays_longer_than_its_runs_are_refused_before_any_cell(tmp_path, snapshot, capsys):
    study = tmp_path / "compare.toml"
    study.write_text('[compare]\nrobots = ["paper_arm"]\nschemes = ["paper"]\nscenarios = ["late"]\n'
                     '[scenarios.late]\nrate = 1000.0\nsensor = { delay = 1000000000 }\n')  # fmt: skip
    before = snapshot(tmp_path)
    code = main(["compare", str(study), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2, err
    assert "sensor delay = 1000000000 samples" in err and "at most" in err, err
    assert "cells, on" not in err  # refused before any cell ran
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("executor", [LocalExecutor, DaskExecutor])
def test_workers_are_capped_at_the_tasks_and_refused_beyond_memory(executor):
    assert executor(workers=24, tasks=1).workers == 1  # compare's one cell: one process, not 24
    assert executor(workers=2, tasks=5).workers == 2
    with pytest.raises(
        ConfigError, match=r"--workers 1000000: .* worker processes need about .* GiB .* at most \d+ fit"
    ):
        executor(workers=10**6, tasks=10**6)
    with pytest.raises(ConfigError, match=r"--workers must be a whole number ≥ 1"):
        worker_count(float("inf"))
