"""Schemes and scenarios of ``armtrack compare`` as registry tables, and the runs on the study
executors: the arm-relative values against plain numpy, the documented ω rules on the built
parts, tables written in a compare file (a scheme, a scenario on MuJoCo's plant), a newly
registered observer in a comparison, the lockstep batch of a chunk against single runs, and
local processes against a two-worker Dask cluster over TCP."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from armtrack.cli import main
from armtrack.compare import (
    PRESETS,
    SCHEMES,
    Comparison,
    Scenario,
    Scheme,
    Task,
    notation,
    robot_case,
    rule_value,
    run_chunk,
    run_comparison,
    run_task,
    scheme_from_table,
)
from armtrack.compare import parts as compare_parts
from armtrack.compare.config import load_comparison
from armtrack.errors import ConfigError, UnknownNameError
from armtrack.parts.registry import OBSERVERS

GRID = (30.0, 100.0, 300.0, 1000.0)


# ---------------------------------------------------------------------- values relative to the arm
def test_arm_relative_values_are_the_cases_own() -> None:
    case = robot_case("paper_arm")
    lam, k1, lim = np.diag(case.Lambda1.matrix), np.diag(case.K1.matrix), np.array([60.0, 20.0])
    table = {"a": "case:K1*Lambda1", "b": "case:Lambda1 + 30", "c": "case:30*Lambda1", "d": "effort:0.02",
             "e": "effort", "f": "cycle:1.2;0.8", "g": "case:K1", "h": 7.0}  # fmt: skip
    out = notation.resolve(table, case, "t")
    np.testing.assert_array_equal(out["a"], np.diag(k1 * lam))
    np.testing.assert_array_equal(out["b"], np.diag(lam + 30.0))
    np.testing.assert_array_equal(out["c"], np.diag(30.0 * lam))
    np.testing.assert_array_equal(out["d"], 0.02 * lim)
    np.testing.assert_array_equal(out["e"], lim)
    assert out["f"] == [1.2, 0.8] and out["g"] is case.K1 and out["h"] == 7.0
    panda = robot_case("panda")
    assert notation.resolve({"s": "cycle:1.2;0.8"}, panda, "t")["s"] == [1.2, 0.8, 1.2, 0.8, 1.2, 0.8, 1.2]
    step, sigma = 2 * np.pi / 2**14, 1e-4
    variance = notation.resolve({"R": "encoder_variance"}, case, "t", lambda: np.full(2, step**2 / 12 + sigma**2))
    np.testing.assert_allclose(variance["R"], [3.835e-4**2 / 12 + 1e-8] * 2, rtol=1e-3)
    assert notation.resolve({"R": "encoder_variance"}, case, "t")["R"] == [1e-12, 1e-12]  # exact q: the floor


@pytest.mark.parametrize(
    ("value", "match"),
    [
        ("case:K2", r"write an expression of Lambda1, K1 and numbers"),
        ("case:__import__('os')", r"write an expression of Lambda1, K1"),
        ("case:K1 - Lambda1", r"with \* and \+"),
        ("cycle:1.2;x", r"write numbers separated by ';'"),
        ("effort:big", r"write 'effort' or 'effort:s'"),
    ],
)
def test_a_malformed_arm_relative_value_is_refused_before_anything_runs(value: str, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        Scenario("x", plant={"damping": value})


def test_the_tuning_rules() -> None:
    assert [rule_value(r, 30.0) for r in ("w", "ω", "2*w", "w^2", "1/w", "0.5*w^3")] == [
        30.0, 30.0, 60.0, 900.0, 1 / 30.0, 0.5 * 27000.0,
    ]  # fmt: skip
    with pytest.raises(ConfigError, match=r"tuning rule 'sqrt\(w\)': write 'w', 'c\*w', 'w\^p', 'c\*w\^p' or 'c/w'"):
        rule_value("sqrt(w)", 30.0)


# ---------------------------------------------------------------------- the documented schemes, built
def test_every_scheme_builds_its_documented_parts_at_an_omega() -> None:
    """The SCHEMES table's rules at ω = 100 rad/s, read from the built parts (paper arm; Panda's K1)."""
    case, w = robot_case("paper_arm"), 100.0
    built = {n: compare_parts.build(case, s, PRESETS["encoder"], w, case.q0_evaluation) for n, s in SCHEMES.items()}
    eye, lam, k1 = np.eye(2), case.Lambda1.matrix, case.K1.matrix
    np.testing.assert_array_equal(built["paper"].observer.L_d.matrix, w * eye)
    np.testing.assert_array_equal(built["dirty_derivative"].observer.bandwidth.matrix, w * eye)
    h, R = 1e-3, (2 * np.pi / 2**14) ** 2 / 12 + 1e-8  # 14-bit encoder, σ = 1e-4 rad
    np.testing.assert_allclose(built["kalman"].observer.measurement_variance, [R, R], rtol=1e-15)
    np.testing.assert_allclose(built["kalman"].observer.accel_density, [w**4 * R * h] * 2, rtol=1e-15)
    assert built["high_gain"].observer.epsilon == 1 / w and built["high_gain"].observer.alpha == (2.0, 1.0)
    np.testing.assert_array_equal(built["high_gain"].limits, [60.0, 20.0])  # saturated at the effort limits
    np.testing.assert_array_equal(built["model_based"].observer.L_p.matrix, 2 * w * eye)
    np.testing.assert_array_equal(built["model_based"].observer.L_v.matrix, w * w * eye)
    sl = built["slotine_li"].controller
    np.testing.assert_array_equal(sl.Lambda.matrix, lam)
    np.testing.assert_array_equal(sl.K_D.matrix, k1)
    ct = built["computed_torque"].controller  # error poles −Λ1 = −2 and −30: s² + 32 s + 60
    np.testing.assert_array_equal(ct.K_p.matrix, 60.0 * eye)
    np.testing.assert_array_equal(ct.K_d.matrix, 32.0 * eye)
    for name in ("paper", "true_velocity", "backward_difference", "kalman", "high_gain", "model_based"):
        np.testing.assert_array_equal(built[name].controller.K1.matrix, k1)
    assert built["backward_difference"].observer.h == h and built["kalman"].observer.h == h
    panda = robot_case("panda")
    pd = compare_parts.build(panda, SCHEMES["pd_gravity"], PRESETS["sampled"], w, panda.q0_evaluation).controller
    M0 = panda.robot.mass_matrix(panda.robot.to_configuration(panda.q0_evaluation))
    np.testing.assert_allclose(pd.K_d.matrix, 30.0 * np.diag(np.diag(M0)), rtol=1e-15)  # K_d = K1 = 30 diag M(q0)
    np.testing.assert_allclose(pd.K_p.matrix, 60.0 * np.diag(np.diag(M0)), rtol=1e-15)  # K_p = K1 Λ1


@pytest.mark.parametrize(
    ("table", "error", "match"),
    [
        ({"observer": {"type": "linear"}, "tuned": {"observer.Ld": "w"}}, ConfigError,
         r"the observer 'linear' has no parameter 'Ld' \(did you mean 'L_d'\?\)"),
        ({"observer": {"type": "linear", "L_d": 30.0}, "tuned": {"observer.L_d": "w"}}, ConfigError,
         r"tuned 'observer.L_d' is also given in the observer table"),
        ({"observer": {"type": "kalmn"}}, UnknownNameError, r"unknown observer 'kalmn' \(did you mean 'kalman'\?\)"),
        ({"observer": {"type": "high_gain"}, "tuned": {"observer.epsilon": "w/2"}}, ConfigError, r"tuning rule 'w/2'"),
        ({"observer": {"type": "linear", "discretization": 1}}, ConfigError, r"discretization: expected a string"),
        ({"tuned": {"plant.damping": "w"}}, ConfigError, r"name a key of the controller or observer"),
        ({"lable": "x"}, ConfigError, r"unknown key 'lable' \(did you mean 'label'\?\)"),
    ],
)  # fmt: skip
def test_a_scheme_table_is_checked_when_read(table: dict, error: type, match: str) -> None:
    with pytest.raises(error, match=match):
        scheme_from_table("mine", table)


# ---------------------------------------------------------------------- one saturation, counted where it acts
def test_the_high_gain_schemes_saturation_is_the_drives() -> None:
    """Its saturation at the effort limits acts in the actuator stage: on the torque-limit
    scenario (the drives at the same limits) the run is the sampled one, and the saturated
    fraction is counted in both (it was 0 there when the controller clipped before the drives)."""
    sampled = run_task(Task("paper_arm", "high_gain", PRESETS["sampled"], 300.0))
    limited = run_task(Task("paper_arm", "high_gain", PRESETS["torque_limits"], 300.0))
    keys = ("rms_error", "max_error", "rms_torque", "peak_torque", "torque_tv", "saturated")
    assert {k: limited[k] for k in keys} == {k: sampled[k] for k in keys}
    assert 0.0 < sampled["saturated"] < 1.0 and sampled["peak_torque"] == 60.0


# ---------------------------------------------------------------------- lockstep inside a chunk
@pytest.mark.parametrize("scenario", ["sampled", "realistic"])
def test_a_chunk_of_omegas_is_one_lockstep_batch_with_the_single_runs_numbers(scenario: str) -> None:
    from armtrack.simulation import native

    if native.module() is None:
        pytest.skip("the compiled sample period is not built: the grid runs one by one")
    tasks = tuple(Task("paper_arm", "paper", PRESETS[scenario], w, "tuning") for w in GRID)
    batch = run_chunk(tasks)
    assert [key for key, _ in batch] == [t.key for t in tasks]
    for (_, row), task in zip(batch, tasks, strict=True):
        alone = run_task(task)
        assert row["lockstep"] == len(GRID) and "lockstep" not in alone
        for k in ("status", "rms_error", "max_error", "rms_torque", "peak_torque", "torque_tv", "rms_velocity_error"):
            assert row[k] == alone[k], k


def test_a_chunk_without_compiled_parts_runs_its_tasks_one_by_one() -> None:
    pytest.importorskip("mujoco")  # MuJoCo's plant has no compiled form (every observer now has one)
    plant = {"type": "mujoco"}
    tasks = tuple(Task("paper_arm", "model_based", PRESETS["sampled"], w, "tuning", plant=plant) for w in (30.0, 100.0))
    rows = [row for _, row in run_chunk(tasks)]
    assert all("lockstep" not in r for r in rows)
    assert [r["rms_error"] for r in rows] == [run_task(t)["rms_error"] for t in tasks]


# ---------------------------------------------------------------------- tables in a compare file
def _file(tmp_path: Path, body: str) -> Path:
    path = tmp_path / "cmp.toml"
    path.write_text('[compare]\nrobots = ["paper_arm"]\ngrid = [100.0, 1000.0]\nworkers = 1\n' + body)
    return path


def test_a_compare_file_defines_a_scheme_and_a_scenario_as_tables(tmp_path: Path) -> None:
    path = _file(
        tmp_path,
        'schemes = ["slotine_kalman"]\nscenarios = ["coarse"]\n'
        '[schemes.slotine_kalman]\nlabel = "Slotine–Li + Kalman filter"\n'
        'controller = { type = "slotine_li", Lambda = "case:Lambda1", K_D = "case:K1" }\n'
        'observer = { type = "kalman", measurement_variance = "encoder_variance" }\n'
        'tuned = { observer.bandwidth = "w" }\n'
        '[scenarios.coarse]\ndescription = "12-bit, 2 samples of delay"\nsensor = { bits = 12, delay = 2 }\n',
    )
    comparison, _ = load_comparison(path)
    (scheme,), (scen,) = comparison.schemes, comparison.scenarios
    assert isinstance(scheme, Scheme) and scheme.tuned == {"observer.bandwidth": "w"} and scheme.sampled_only
    rows = run_comparison(comparison)
    assert [(r["scheme"], r["scenario"], r["tuning"]) for r in rows] == [
        ("slotine_kalman", "coarse", "same_bandwidth"), ("slotine_kalman", "coarse", "tuned"),
    ]  # fmt: skip
    tuned = rows[1]
    assert [t["bandwidth"] for t in tuned["tuning_runs"]] == [100.0, 1000.0]
    # the tuned row is the single run at the chosen ω, built from the same tables
    again = run_task(comparison.task("paper_arm", scheme, scen, tuned["bandwidth"]))
    assert tuned["rms_error"] == again["rms_error"] and tuned["status"] == "ok"
    path.write_text(path.read_text().replace("[schemes.slotine_kalman]", "[schemes.paper]"))
    with pytest.raises(ConfigError, match=r"\[schemes.paper\] has the name of a built-in scheme"):
        load_comparison(path)


def test_the_plant_option_puts_every_scenario_on_that_plant(tmp_path: Path, capsys) -> None:
    pytest.importorskip("mujoco")
    out = tmp_path / "cmp"
    argv = ["compare", "--robot", "paper_arm", "--schemes", "paper", "--scenarios", "sampled", "friction",
            "--plant", "mujoco", "--workers", "1", "--out", str(out), "--no-progress"]  # fmt: skip
    assert main(argv) == 0
    data = json.loads((out / "comparison.json").read_text())
    assert data["meta"]["plant"] == {"type": "mujoco"}
    by = {(r["scenario"], r["tuning"]): r for r in data["rows"]}
    # MuJoCo's dynamics of the same URDF: the error of the ideal plant, not its last bits
    pinocchio = run_task(Task("paper_arm", "paper", PRESETS["sampled"], 30.0))
    mujoco = by[("sampled", "same_bandwidth")]
    assert mujoco["status"] == "ok" and mujoco["rms_error"] != pinocchio["rms_error"]
    assert mujoco["rms_error"] == pytest.approx(pinocchio["rms_error"], rel=0.05)
    # the friction preset's smooth-Coulomb velocity is a Pinocchio-plant key: refused, with the reason
    refused = by[("friction", "same_bandwidth")]
    assert refused["status"] == "refused" and "unknown key 'friction_velocity'" in refused["note"]


def test_a_newly_registered_observer_reaches_a_comparison(monkeypatch, tmp_path: Path) -> None:
    """One module and one registry line: the observer is then a scheme's table in a compare file."""
    module = tmp_path / "my_observer.py"
    module.write_text(
        "from armtrack.parts.observers.dirty_derivative import DirtyDerivativeObserver\n"
        "from armtrack.parts.parameters import Kind, declare\n"
        "class HalfBandwidth(DirtyDerivativeObserver):\n"
        "    PARAMETERS = declare(omega=Kind.NUMBER)\n"
        "    def __init__(self, robot, omega: float = 30.0) -> None:\n"
        "        super().__init__(robot, omega / 2)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setitem(OBSERVERS._entries, "half_bandwidth", "my_observer:HalfBandwidth")
    path = _file(
        tmp_path,
        'schemes = ["half"]\nscenarios = ["sampled"]\n[schemes.half]\n'
        'controller = { type = "backstepping", Lambda1 = "case:Lambda1", K1 = "case:K1" }\n'
        'observer = { type = "half_bandwidth" }\ntuned = { observer.omega = "2*w" }\n',
    )
    rows = run_comparison(load_comparison(path)[0])
    # ω ↦ omega = 2ω ↦ the filter's B = ω: the dirty-derivative scheme's numbers
    same = run_task(Task("paper_arm", "dirty_derivative", PRESETS["sampled"], 30.0))
    assert rows[0]["rms_error"] == same["rms_error"] and rows[0]["scheme"] == "half"


# ---------------------------------------------------------------------- the executors
@pytest.mark.slow
def test_local_and_two_dask_workers_over_tcp_give_identical_comparison_tables(tmp_path: Path) -> None:
    from distributed import LocalCluster

    small = {"robots": ("paper_arm",), "schemes": ("paper", "kalman", "true_velocity"),
             "scenarios": (PRESETS["ideal"], PRESETS["encoder"]), "grid": (100.0, 1000.0)}  # fmt: skip
    tables = {"in-process": run_comparison(Comparison(**small, workers=1))}
    tables["local, 2 processes"] = run_comparison(Comparison(**small, workers=2))
    tables["dask, 2 workers"] = run_comparison(Comparison(**small, executor="dask", workers=2))
    with LocalCluster(n_workers=2, threads_per_worker=1, host="127.0.0.1", protocol="tcp", dashboard_address=None) as c:
        assert c.scheduler_address.startswith("tcp://127.0.0.1:")
        tables["dask scheduler"] = run_comparison(Comparison(**small, executor="dask", scheduler=c.scheduler_address))

    def numbers(rows: list[dict]) -> list[dict]:
        return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]

    first = numbers(tables["in-process"])
    assert len(first) == 3 * 2 * 2
    for name, rows in tables.items():
        assert numbers(rows) == first, name
