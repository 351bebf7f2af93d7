"""``armtrack bench``: the command runs, prints its tables and writes the documented keys.

Only that the command works is tested here; timings are never asserted (they depend on the
machine and its load).
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from armtrack.cli import main

# on one worker (`make test` distributes with --dist loadgroup, one test at a time otherwise):
# `armtrack bench --quick` runs once (its module fixture), not once per worker
pytestmark = pytest.mark.xdist_group("bench")


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[subprocess.CompletedProcess, Path]:
    out = tmp_path_factory.mktemp("bench") / "tmp.json"
    proc = subprocess.run(
        [sys.executable, "-m", "armtrack", "bench", "--quick", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    return proc, out


def test_quick_bench_writes_every_section(quick_run) -> None:
    proc, out = quick_run
    assert proc.returncode == 0, proc.stderr
    results = json.loads(out.read_text())
    assert results["quick"] is True
    assert {"cpu", "cores", "pinocchio", "numpy", "python"} <= set(results["machine"])
    assert {(r["robot"], r["form"]) for r in results["controller"]} == {
        (robot, form) for robot in ("paper arm", "panda") for form in ("matrix", "rnea")
    }
    for row in results["controller"]:
        assert {"armtrack_us", "pinocchio_us", "ratio", "ratio_min", "ratio_max"} <= set(row)
    assert [(r["robot"], r["plant"]) for r in results["single_run"]] == [
        ("paper arm", "ideal"), ("panda", "ideal"), ("paper arm", "damping+friction"), ("panda", "damping+friction"),
        ("paper arm", "mujoco (RK4)"), ("panda", "mujoco (RK4)"),
    ]  # fmt: skip
    for row in results["single_run"]:
        assert row["ratio_vs_bare"] > 0
        assert {"armtrack_s", "bare_s", "ratio_vs_bare_min", "ratio_vs_bare_max"} <= set(row)
        # the pre-check simulate() runs by default is timed on its own and reported beside
        assert {"stability_check_s", "stability_check_s_min", "ratio_vs_bare_with_check"} <= set(row)
        assert row["max_difference"] < 1e-9  # armtrack and the bare loop compute the same run
    assert [r["n_runs"] for r in results["batch"]] == [1, 10, 100, 1000]
    for row in results["batch"]:
        assert {"robot_seconds_per_second_min", "robot_seconds_per_second_max"} <= set(row)
        assert row["robot_seconds_per_second"] > 0 and row["diverged"] == 0 and row["vs_simulate"] > 0
    assert [r["n"] for r in results["scaling"]] == [2, 4, 8, 16, 32, 64]
    for row in results["scaling"]:
        assert {"matrix_us", "rnea_us", "speedup"} <= set(row)
    for row in results["single_run"]:  # the same run on the Python sample period, beside
        assert row["implementation"] in ("compiled", "python") and row["python_ratio_vs_bare"] > 0
    assert [r["robot"] for r in results["continuous"]] == ["paper arm", "panda"]
    for cont in results["continuous"]:
        assert cont["ratio_vs_bare"] > 0 and cont["tolerance"] == 1e-8 and cont["output_dt"] == 1e-3
        assert cont["max_difference"] < 1e-5  # the same ODE at tolerance 1e-8 (DOP853 and RK45)
        assert cont["rhs"] in ("compiled", "python")
    for row in results["mujoco"]:  # present when mujoco is installed
        assert row["ratio_vs_mujoco"] > 0 and row["max_difference"] < 1e-6
    for robot in ("paper arm", "panda"):  # every scheme with compiled parts, the compensating ones included
        schemes = {r["scheme"] for r in results["parts"] if r["robot"] == robot}
        assert {"slotine_li", "friction_feedforward", "integral_backstepping", "adaptive_backstepping"} <= schemes
    for row in results["parts"]:
        assert row["ratio_vs_python"] > 0 and row["max_difference"] < 1e-9
    assert [r["robot"] for r in results["compensation"]] == ["paper arm", "panda"]
    for row in results["compensation"]:  # the disturbance observer's period beside the paper scheme's
        assert row["ratio_vs_paper"] > 0 and row["implementation"] == row["paper_implementation"]
        assert {"disturbance_observer_s", "paper_s", "ratio_vs_paper_min", "ratio_vs_paper_max"} <= set(row)
    for row in results["floor"]:  # present when the compiled extension is built
        assert row["floor_us"] > 0


def test_quick_bench_prints_tables_and_progress(quick_run) -> None:
    proc, _ = quick_run
    assert "ratio_vs_bare" in proc.stdout and "robot-s/s" in proc.stdout
    assert "[1/4]" in proc.stderr and "[4/4]" in proc.stderr


def test_existing_output_is_not_replaced_without_force(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "bench.json"
    out.write_text("{}")
    assert main(["bench", "--quick", "--out", str(out)]) == 2
    assert "already exists; pass --force to replace it" in capsys.readouterr().err
    assert out.read_text() == "{}"


def test_an_unusable_output_path_fails_before_measuring(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    assert main(["bench", "--quick", "--out", str(blocker / "bench.json")]) == 2
    err = capsys.readouterr()
    assert f"cannot write to the folder of the benchmark file {blocker}: {blocker} is a file, not a folder" in err.err
    assert err.out == ""  # nothing was measured
