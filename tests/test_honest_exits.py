"""Remedies that can be followed and honest exits (issue 23): the RK4 stiffness refusal names
``--substeps`` / ``[simulation] substeps`` and following it runs; a sampled run that the
sampled-loop check predicted unstable and whose error then grows exits 6 with the verdict;
``certify`` refuses a reference that leaves the joint limits; ``-v`` shows what ran and why."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from armtrack import Robot, SampledLoopWarning, simulate
from armtrack.cli import build_parser, main
from armtrack.cli._console import EXIT_CODES, EXIT_GROWING
from armtrack.experiment import experiment_from_dict
from armtrack.parts.plants import PinocchioPlant
from armtrack.trajectories import paper_case

STIFF = ["--plant", "pinocchio:friction=2,friction_velocity=0.0005"]  # λ = f_c/(v_s m_min) ≈ 4.8e4 1/s


def _track(tmp_path: Path, name: str, *extra: str) -> list[str]:
    return ["-q", "track", "--robot", "paper_arm", "--trajectory", "paper2", "--mode", "sampled",
            "--t-final", "1", "--out", str(tmp_path / name), *extra]  # fmt: skip


def test_the_stiffness_remedy_can_be_followed(tmp_path: Path, capsys) -> None:
    assert main(_track(tmp_path, "a", *STIFF)) == 2
    err = capsys.readouterr().err
    assert "(--substeps N, or [simulation] substeps = N in an experiment file)" in err, err
    need = int(re.search(r"Use substeps ≥ (\d+)", err).group(1))
    # the bound is the RK4 stability bound λ h / 2.5 with λ = f_c / (v_s m_min) (no damping here)
    m_min = np.linalg.eigvalsh(Robot.paper_arm().mass_matrix(np.zeros(2))).min()
    assert need == int(np.ceil(2.0 / 0.0005 / m_min * 1e-3 / 2.5))
    assert main(_track(tmp_path, "b", *STIFF, "--substeps", str(need - 1))) == 2
    capsys.readouterr()
    assert main(_track(tmp_path, "c", *STIFF, "--substeps", str(need))) == 0
    summary = json.loads((tmp_path / "c" / "summary.json").read_text())
    assert summary["settings"]["simulation"]["substeps"] == need
    # the same run from Python: the file holds its numbers
    plant = PinocchioPlant(Robot.paper_arm(), friction=2.0, friction_velocity=0.0005)
    res = simulate(Robot.paper_arm(), paper_case(2), t_final=1.0, mode="sampled", plant=plant, substeps=need)
    rows = np.loadtxt(tmp_path / "c" / "trajectory.csv", delimiter=",", skiprows=1)
    np.testing.assert_allclose(rows[:, 1], res.q[::10, 0], rtol=1e-9, atol=1e-12)


def test_substeps_in_an_experiment_file(tmp_path: Path, capsys) -> None:
    base = (
        '[robot]\nexample = "paper_arm"\n[trajectory]\nfamily = "paper2"\n[plant]\nfriction = 2.0\n'
        'friction_velocity = 0.0005\n[simulation]\nmode = "sampled"\nt_final = 0.5\n{extra}[output]\ndir = "out"\n'
    )
    path = tmp_path / "exp.toml"
    for extra, code, message in (
        ("substeps = 40\n", 0, None),
        ("substeps = 0\n", 2, r"\[simulation\] substeps \(CLI: --substeps\) must be a whole number of RK4 steps"),
        ("substeps = 2.5\n", 2, r"substeps .* must be a whole number"),
        ("substeps = true\n", 2, r"substeps .* must be a whole number"),
        ("substep = 4\n", 2, r"unknown key 'substep'.*did you mean 'substeps'"),
    ):
        path.write_text(base.format(extra=extra))
        assert main(["-q", "run", str(path), "--force"]) == code, extra
        err = capsys.readouterr().err
        if message:
            assert re.search(message, err), err


def test_a_growing_unstable_run_exits_6_with_the_verdict(tmp_path: Path, capsys) -> None:
    # the Kinova with K1 = 30 diag M(q0) at 1 kHz: ρ ≈ 1.003 predicted, ‖q̇ − q̂̇‖ grows to ~13 rad/s by 10 s
    out = tmp_path / "kinova"
    code = main(["-q", "track", "--robot", "kinova", "--trajectory", "quintic:delta=0.5", "--mode", "sampled",
                 "--gains", "K1=mdiag:30", "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert code == EXIT_GROWING == 6
    assert re.search(r"armtrack track: the sampled loop was predicted unstable \(ρ = 1\.00\d+ ≥ 1", err), err
    assert "the run's error grows" in err and "(exit code 6)" in err
    summary = json.loads((out / "summary.json").read_text())  # the results were written
    verdict = summary["sampled_loop"]
    assert verdict["diverging"] and verdict["rho"] >= 1 and not verdict["stable"]
    # the growth ratio, recomputed in plain numpy from the same run at full rate (the file's rows are 10 ms apart)
    exp = load_experiment_tables(summary)
    with pytest.warns(SampledLoopWarning):
        res = exp.simulate()
    t, e = res.t, np.linalg.norm(res.v - res.v_hat, axis=1)
    late, before = e[t >= 7.5].max(), e[(t >= 5.0) & (t < 7.5)].max()
    assert late / before > 100 and verdict["growth"]["velocity_error"] == pytest.approx(late / before, rel=1e-12)


def load_experiment_tables(summary: dict):
    """The experiment of a track summary, rebuilt from its settings (robot, reference, gains)."""
    settings = summary["settings"]
    return experiment_from_dict(
        {
            "robot": {"example": settings["robot"]["name"]},
            "trajectory": settings["trajectory"]["spec"],
            "gains": {"K1": settings["gains"]["given"]["K1"]},
            "simulation": {"mode": "sampled", "rate": settings["simulation"]["rate"], "t_final": 10.0},
        },
        base_dir=".",
    )


def test_a_brief_unstable_passage_that_recovers_exits_0(tmp_path: Path, capsys) -> None:
    # the paper's Case 1 at 100 Hz: ρ ≥ 1 near t = 0 only, the errors then decay
    out = tmp_path / "p100"
    code = main(["-q", "track", "--robot", "paper_arm", "--trajectory", "paper1", "--mode", "sampled",
                 "--rate", "100", "--out", str(out)])  # fmt: skip
    assert code == 0 and "UNSTABLE" in capsys.readouterr().err  # warned, not failed
    verdict = json.loads((out / "summary.json").read_text())["sampled_loop"]
    assert not verdict["stable"] and not verdict["diverging"] and max(verdict["growth"].values()) < 1
    # continuous mode: no sampled-loop check, no verdict
    assert main(["-q", "track", "--robot", "paper_arm", "--trajectory", "paper2", "--t-final", "1",
                 "--out", str(tmp_path / "c")]) == 0  # fmt: skip
    assert json.loads((tmp_path / "c" / "summary.json").read_text())["sampled_loop"] is None


def test_exit_codes_are_documented_in_help() -> None:
    text = build_parser().format_help()
    assert "    6  track/run: the sampled loop was predicted unstable (ρ ≥ 1) and the run's error grows" in text
    assert set(EXIT_CODES) == {0, 1, 2, 3, 4, 5, 6, 7, 130}


def test_certify_refuses_a_reference_outside_the_limits(slide_arm_urdf: Path, tmp_path: Path, capsys) -> None:
    urdf = slide_arm_urdf
    out = tmp_path / "cert"
    assert main(["certify", "--urdf", str(urdf), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "certify's reference --trajectory exponential:delta=1.25,rate=1 (the default): the reference " in err
    assert re.search(r"joint 'slide': q_d = 0\.45\d* m at t = 0\.4\d* s, upper limit 0\.45 m", err), err
    assert not out.exists()  # refused before the search, nothing written
    assert main(["-q", "certify", "--urdf", str(urdf), "--trajectory", "exponential:delta=0.2,rate=1",
                 "--samples", "50", "--out", str(out)]) == 0  # fmt: skip
    assert (out / "certificate.json").is_file()


def test_verbose_shows_what_ran_and_why(tmp_path: Path, capsys) -> None:
    assert main(["-v", *_track(tmp_path, "v")[1:]]) == 0
    debug = [line for line in capsys.readouterr().err.splitlines() if line.startswith("debug: ")]
    text = "\n".join(debug)
    assert "debug: parts: controller BacksteppingController, observer LinearVelocityObserver" in text
    assert "debug: plant: pinocchio (ideal: True)" in text
    assert re.search(r"debug: sample period: (compiled|python) \(", text), text
    assert "debug: solver: 1000 periods of 1 ms, RK4 x1 per sample" in text
    assert re.search(r"debug: sampled-loop check: ρ = 0\.99\d+, locally stable", text), text
    assert main(["-v", "track", "--robot", "paper_arm", "--trajectory", "paper2", "--t-final", "1",
                 "--out", str(tmp_path / "vc")]) == 0  # fmt: skip
    text = capsys.readouterr().err
    assert re.search(r"debug: solver: DOP853 \(rtol 1e-10, atol 1e-10\), \d+ steps, \d+ evaluations", text), text
    assert re.search(r"debug: continuous right-hand side: (compiled|python)", text), text
    assert main(_track(tmp_path, "q", "--force")) == 0  # -q: no debug, no notes
    assert "debug:" not in capsys.readouterr().err
