"""``armtrack compare``: scenario presets and files, figures of merit against plain numpy, the
tuned column chosen on the tuning reference (started at the evaluation's offset from its
reference) and scored on the evaluation one, every scheme
converging on the ideal paper arm, and the command's files and errors. (Schemes and scenarios
as registry tables, and the runs on the executors: tests/test_compare_tables.py.)"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from armtrack import simulate
from armtrack.cli import main
from armtrack.compare import (
    PRESETS,
    SCHEMES,
    Comparison,
    Scenario,
    Task,
    load_scenarios,
    robot_case,
    run_comparison,
    run_task,
)
from armtrack.compare import parts as compare_parts
from armtrack.compare.config import load_comparison
from armtrack.errors import ConfigError, UnknownNameError

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


# ------------------------------------------------------------------ scenarios
def test_presets_are_the_issue_list_and_realistic_is_all_of_them() -> None:
    assert list(PRESETS) == [
        "ideal", "sampled", "encoder", "delay", "friction", "mismatch", "torque_limits", "realistic",
    ]  # fmt: skip
    real = PRESETS["realistic"]
    assert PRESETS["ideal"].mode == "continuous" and real.mode == "sampled" and real.rate == 1000.0
    assert real.sensor == {**PRESETS["encoder"].sensor, **PRESETS["delay"].sensor}
    assert real.actuator == {**PRESETS["delay"].actuator, **PRESETS["torque_limits"].actuator}
    assert (real.plant, real.model) == (PRESETS["friction"].plant, PRESETS["mismatch"].model)
    assert 2 * np.pi / 2 ** PRESETS["encoder"].sensor["bits"] == pytest.approx(3.835e-4, rel=1e-3)


def test_mass_mismatch_alternates_plus_and_minus_twenty_percent() -> None:
    case = robot_case("paper_arm")
    built = compare_parts.build(case, SCHEMES["paper"], PRESETS["mismatch"], 30.0, case.q0_evaluation)
    masses = [built.model.model.inertias[i].mass / case.robot.model.inertias[i].mass for i in (1, 2)]
    np.testing.assert_allclose(masses, [1.2, 0.8])
    assert built.controller.robot is built.model and built.observer.robot is built.model


def test_scenario_files_and_their_errors(tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    f.write_text('[scenarios.coarse]\ndescription = "10-bit"\nsensor = { bits = 10, delay = 2 }\n')
    (s,) = load_scenarios(f).values()
    assert (s.name, s.sensor, s.mode) == ("coarse", {"bits": 10, "delay": 2}, "sampled")
    f.write_text("[scenarios.coarse]\nsensor = { bit = 10 }\n")
    with pytest.raises(
        ConfigError, match=r"scenario 'coarse': \[sensor\] \(encoder\): unknown key 'bit' \(did you mean 'bits'\?\)"
    ):
        load_scenarios(f)
    f.write_text("[scenarios.coarse]\nencoder_bits = 10\n")
    with pytest.raises(ConfigError, match=r"'encoder_bits' is now written in the part tables: sensor = \{ bits = … \}"):
        load_scenarios(f)
    with pytest.raises(ConfigError, match=r"\[sensor\] \(encoder\) delay: expected a whole number, got float 1\.5"):
        Scenario("x", sensor={"delay": 1.5})
    with pytest.raises(ConfigError, match='sampled-loop effects; use mode = "sampled"'):
        Scenario("x", mode="continuous", sensor={"bits": 14})


# ------------------------------------------------------------------ one run and its figures of merit
def test_figures_of_merit_match_plain_numpy_on_the_same_run() -> None:
    from armtrack.parts.controllers import BacksteppingController
    from armtrack.parts.observers import LinearVelocityObserver

    case = robot_case("paper_arm")
    row = run_task(Task("paper_arm", "paper", PRESETS["sampled"], 30.0))
    ctrl, obs = BacksteppingController(case.robot, case.Lambda1, case.K1), LinearVelocityObserver(case.robot, 30.0)
    res = simulate(case.robot, case.evaluation, ctrl, obs, mode="sampled", rate=1000.0, t_final=case.t_final,
                   q0=case.q0_evaluation, check_stability=False)  # fmt: skip
    win = res.t >= case.settle_time
    z = np.sqrt(((res.q - res.q_ref) ** 2).sum(axis=1))
    tau = res.tau
    assert row["rms_error"] == pytest.approx(np.sqrt(np.mean(z[win] ** 2)), rel=1e-12)
    assert row["max_error"] == pytest.approx(z[win].max(), rel=1e-12)
    tv = sum(abs(tau[k + 1, j] - tau[k, j]) for k in np.flatnonzero(win)[:-1] for j in range(2))
    assert row["torque_tv"] == pytest.approx(tv / (res.t[win][-1] - res.t[win][0]), rel=1e-9)
    assert row["peak_torque"] == pytest.approx(np.abs(tau).max())
    ve = np.sqrt(((res.v - res.v_hat) ** 2).sum(axis=1))
    assert row["rms_velocity_error"] == pytest.approx(np.sqrt(np.mean(ve[win] ** 2)), rel=1e-12)
    assert row["status"] == "ok" and not row["diverged"] and row["saturated"] == 0.0


def test_a_diverging_run_is_recorded_with_its_time() -> None:
    # the Kalman filter at ω = 30 rad/s lags the K1 = 30 velocity loop of the paper arm (K1/M₂₂ ≈ 73 rad/s)
    row = run_task(Task("paper_arm", "kalman", PRESETS["sampled"], 30.0))
    assert row["status"] == "diverged" and row["diverged"] and 0.0 < row["diverged_at"] < 5.0
    assert row["rms_error"] == float("inf")


def test_sampled_only_sources_have_no_continuous_cell() -> None:
    for name in ("backward_difference", "kalman"):
        row = run_task(Task("paper_arm", name, PRESETS["ideal"], 30.0))
        assert row["status"] == "n/a"


def test_saturation_is_counted_against_the_limits() -> None:
    row = run_task(Task("paper_arm", "paper", PRESETS["torque_limits"], 30.0))
    assert row["status"] == "ok" and 0.0 < row["saturated"] < 0.5
    assert row["peak_torque"] <= 60.0 + 1e-9


# ------------------------------------------------------------------ every scheme on the ideal arm
#: ω per scheme at which its loop converges on the paper arm (from the same-bandwidth rules);
#: the Kalman and high-gain observers need ω well above the velocity loop's K1/M ≈ 70–360 rad/s
CONVERGING = {"kalman": 1000.0, "high_gain": 300.0}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SCHEMES))
def test_every_scheme_converges_on_the_ideal_paper_arm(name: str) -> None:
    # From 0.2 rad off the reference: the error falls by two orders of magnitude for the schemes
    # with the model's feed-forward; PD + gravity has none and keeps ~|M q̈_d + C q̇_d + friction|/K_p.
    case = robot_case("paper_arm")
    scheme = SCHEMES[name]
    w = CONVERGING.get(name, 30.0)
    built = compare_parts.build(case, scheme, PRESETS["sampled"], w, np.array([0.2, 0.2]))
    ctrl, obs = built.controller, built.observer
    stages = {} if built.actuator is None else {"actuator": built.actuator}  # high_gain: saturated at the limits
    sampled = {"mode": "sampled", "rate": 1000.0, "check_stability": False}
    kw = sampled if scheme.sampled_only else {"rtol": 1e-8, "atol": 1e-8}
    res = simulate(case.robot, case.evaluation, ctrl, obs, t_final=6.0, q0=[0.2, 0.2], **kw, **stages)
    z = np.linalg.norm(res.tracking_error, axis=1)
    late = z[res.t >= 4.0].max()
    if name == "pd_gravity":
        # no feed-forward: a residual of about ‖M q̈_d + C q̇_d‖ / K_p ≤ m_M √2 |q̈_d| / (K1 Λ1)
        # = 3.67 · 1.41 · 1 / 60 ≈ 0.086 rad (m_M of the paper arm, |q̈_d| ≤ 1 rad/s²)
        assert late < 0.086, f"{name}: ‖z1‖ = {late:.3g} after 4 s"
        return
    # the filtered differences lag by ~1/ω; the high-gain observer leaves an O(ε) residual
    bound = {"computed_torque": 0.15, "dirty_derivative": 0.15, "high_gain": 0.02}.get(name, 0.01)
    assert late < bound * z[0], f"{name}: ‖z1‖ = {late:.3g} after 4 s from {z[0]:.3g}"


# ------------------------------------------------------------------ the tuned column
@pytest.mark.slow
def test_tuned_column_is_chosen_on_the_tuning_reference_and_scored_on_the_evaluation_one() -> None:
    comparison = Comparison(robots=("paper_arm",), schemes=("dirty_derivative", "backward_difference"),
                            scenarios=(PRESETS["sampled"],), grid=(30.0, 300.0), workers=1)  # fmt: skip
    rows = run_comparison(comparison)
    tuned = next(r for r in rows if r["scheme"] == "dirty_derivative" and r["tuning"] == "tuned")
    scores = {t["bandwidth"]: t["rms_error"] for t in tuned["tuning_runs"]}
    assert tuned["bandwidth"] == min(scores, key=scores.get)
    assert tuned["role"] == "evaluation"
    again = run_task(Task("paper_arm", "dirty_derivative", PRESETS["sampled"], tuned["bandwidth"]))
    assert tuned["rms_error"] == again["rms_error"]
    tuning = run_task(Task("paper_arm", "dirty_derivative", PRESETS["sampled"], tuned["bandwidth"], "tuning"))
    assert tuning["rms_error"] == scores[tuned["bandwidth"]] != tuned["rms_error"]
    case = robot_case("paper_arm")
    t = np.linspace(0, 3, 7)
    assert np.max(np.abs(case.tuning.evaluate_many(t)[0] - case.evaluation.evaluate_many(t)[0])) > 0.1
    same = [r for r in rows if r["scheme"] == "backward_difference"]
    assert [r["tuning"] for r in same] == ["same_bandwidth", "tuned"] and same[0]["rms_error"] == same[1]["rms_error"]


@pytest.mark.parametrize("robot", ["paper_arm", "panda"])
def test_the_tuning_run_starts_at_the_evaluation_runs_offset_from_its_reference(robot: str) -> None:
    """docs/compare.md, "Where the tuning run starts": both runs start from rest at the same
    offset q(0) − q_d(0) from their own reference. The references' starts from their closed forms
    (q_d = offset + a sin(2πf t + φ) at t = 0), not from compare's code: paper arm, evaluation
    sin 0 = 0 and tuning 0.2 + 0.7 sin 0.5 (0.536 rad, where its tuning run used to start from 0);
    Panda, the SRDF posture and the posture + 0.15 sin 0.3; the offsets 0 and 0.05 rad."""
    case = robot_case(robot)
    n = case.robot.nv
    if robot == "paper_arm":
        starts, offset = {"evaluation": np.zeros(n), "tuning": np.full(n, 0.2 + 0.7 * np.sin(0.5))}, np.zeros(n)
    else:
        posture = case.robot.to_coordinates(case.robot.reference_configuration())
        starts, offset = {"evaluation": posture, "tuning": posture + 0.15 * np.sin(0.3)}, np.full(n, 0.05)
    for role, q_d0 in starts.items():
        traj, q0, _, _ = case.reference(role)
        np.testing.assert_allclose(traj.evaluate(0.0)[0], q_d0, rtol=0, atol=1e-15)
        np.testing.assert_allclose(q0 - q_d0, offset, rtol=0, atol=1e-15)
        # the run compare makes starts there: its recorded ‖q(0) − q_d(0)‖ at t = 0
        row = run_task(Task(robot, "true_velocity", PRESETS["sampled"], 30.0, role))
        assert row["trace"]["t"][0] == 0.0
        assert row["trace"]["error"][0] == pytest.approx(np.linalg.norm(offset), abs=1e-15)
    assert np.linalg.norm(starts["tuning"] - starts["evaluation"]) > 0.1  # two different motions


# ------------------------------------------------------------------ the command
def test_compare_command_writes_its_files_and_protects_them(tmp_path: Path, capsys) -> None:
    out = tmp_path / "cmp"
    argv = ["compare", "--robot", "paper_arm", "--schemes", "true_velocity", "backward_difference", "--scenarios",
            "sampled", "torque_limits", "--out", str(out), "--workers", "1", "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    names = {p.name for p in out.iterdir()}
    assert names == {"comparison.csv", "comparison.json", "comparison.md", "traces.json", "errors_paper_arm.png",
                     "rms_map.png"}  # fmt: skip
    with (out / "comparison.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 2 * 2 * 2  # schemes × scenarios × columns
    data = json.loads((out / "comparison.json").read_text())
    assert data["meta"]["grid"] == [30.0, 100.0, 300.0, 1000.0] and len(data["rows"]) == 8
    md = (out / "comparison.md").read_text()
    assert "## paper_arm, same bandwidth" in md and "Verdict:" in md and "**" in md
    capsys.readouterr()
    assert main(argv) == 2
    assert "pass --force" in capsys.readouterr().err


def test_compare_command_refuses_unknown_names(capsys) -> None:
    assert main(["compare", "--schemes", "kalmn"]) == 2
    assert "unknown scheme 'kalmn' (did you mean 'kalman'?)" in capsys.readouterr().err
    assert main(["compare", "--robot", "pnda"]) == 2
    assert "unknown robot 'pnda' (did you mean 'panda'?)" in capsys.readouterr().err


def test_example_compare_file_loads_and_bad_files_are_refused(tmp_path: Path) -> None:
    comparison, out = load_comparison(EXAMPLES / "compare_paper_arm.toml")
    assert comparison.robots == ("paper_arm",) and out is not None
    assert {s.name for s in comparison.scenarios} >= {"ideal", "realistic"}
    bad = tmp_path / "bad.toml"
    bad.write_text("[compare]\nschemes = ['kalmn']\n")
    with pytest.raises(UnknownNameError, match="unknown scheme 'kalmn' \\(did you mean 'kalman'\\?\\)"):
        load_comparison(bad)
    bad.write_text("[compare]\ngrids = [30.0]\n")
    with pytest.raises(ConfigError, match="unknown key 'grids' \\(did you mean 'grid'\\?\\)"):
        load_comparison(bad)
    bad.write_text("[compare]\ngrid = [30.0, -1.0]\n")
    with pytest.raises(ConfigError, match=r"grid must be a positive number, got -1\.0"):
        load_comparison(bad)


# ------------------------------------------------------------------ the verdict
def _row(scheme: str, scenario: str, rms: float | None, status: str = "ok") -> dict:
    return {"robot": "r", "scheme": scheme, "scenario": scenario, "tuning": "tuned", "status": status,
            "rms_error": float("inf") if rms is None else rms, "diverged_at": 0.7, "bandwidth": 30.0}  # fmt: skip


def test_verdict_is_written_from_the_numbers() -> None:
    from armtrack.compare.report import best_per_scenario, table, verdict

    rows = [
        _row("paper", "a", 2e-4), _row("kalman", "a", 1e-4), _row("true_velocity", "a", 1e-5),
        _row("paper", "b", 1.00e-3), _row("kalman", "b", 1.05e-3),
        _row("paper", "c", None, "diverged"), _row("kalman", "c", 3e-3),
    ]  # fmt: skip
    assert best_per_scenario(rows, "r", "tuned") == {"a": "kalman", "b": "paper", "c": "kalman"}
    lines = verdict(rows, "r", "tuned", ["a", "b", "c"])
    assert lines[0] == (
        "- **a**: best kalman (1.00e-04 rad); 2× lower than the paper's scheme (2.00e-04, rank 2 of 2); "
        "the true-velocity yardstick reaches 1.00e-05."
    )
    assert "a tie with the next, kalman (1.05e-03, within 10 %)" in lines[1]
    assert "the paper's scheme: div. 0.7 s" in lines[2] and "diverged: paper" in lines[2]
    md = table(rows, "r", "tuned", ["paper", "kalman", "true_velocity"], ["a", "b", "c"])
    assert "| kalman | **1.00e-04 (ω=30)** |" in md and "| true_velocity | 1.00e-05 (ω=30) |" in md


def test_a_comparison_is_checked_when_built() -> None:
    with pytest.raises(UnknownNameError, match="unknown scheme 'kalmn' \\(did you mean 'kalman'\\?\\)"):
        Comparison(schemes=("kalmn",))
    with pytest.raises(UnknownNameError, match="unknown robot 'pnda'"):
        Comparison(robots=("pnda",))
    with pytest.raises(ConfigError, match="grid must be positive bandwidths"):
        Comparison(grid=(30.0, 0.0))
    with pytest.raises(ConfigError, match="Scenario objects"):
        Comparison(scenarios=("sampled",))  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=r"schemes \['paper'\] are given twice"):
        Comparison(schemes=("paper", "paper"))
    with pytest.raises(ConfigError, match="executor must be one of local, dask"):
        Comparison(executor="ray")
    with pytest.raises(ConfigError, match=r"--scheduler applies to --executor dask"):
        Comparison(scheduler="tcp://127.0.0.1:8786")
    with pytest.raises(ConfigError, match=r"--scheduler and --workers contradict each other"):
        Comparison(executor="dask", scheduler="tcp://127.0.0.1:8786", workers=2)
    with pytest.raises(ConfigError, match=r"--plant: \[plant\] \(mujoco\): unknown key 'integrater'"):
        Comparison(plant={"type": "mujoco", "integrater": "euler"})
