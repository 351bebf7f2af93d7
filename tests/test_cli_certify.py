"""``armtrack certify``: report, certificate.json, overwrite protection and bad input.

Expected numbers are written out here: for the paper's arm and the documented state, V0 =
1.25² · 1ᵀ M(0) 1 with M from the closed form, v_M = 1.25 √2 (‖q̇_d(0)‖ of Case 1).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from armtrack.cli import main
from armtrack.models import closed_form as cf
from armtrack.robot import Robot

PANDA = ["--robot", "panda", "--lock", "panda_finger_joint1", "panda_finger_joint2"]


def _run(argv: list[str], capsys) -> tuple[int, str, str]:
    rc = main(argv)
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_paper_arm_certificate(tmp_path: Path, capsys) -> None:
    rc, out, _ = _run(["certify", "--robot", "paper_arm", "--samples", "500", "--out", str(tmp_path)], capsys)
    assert rc == 0
    data = json.loads((tmp_path / "certificate.json").read_text(encoding="utf-8"))
    V0 = 1.25**2 * float(cf.mass_matrix(np.zeros(2)).sum())
    assert data["V0"] == pytest.approx(V0, rel=1e-12)
    assert data["v_M"] == pytest.approx(1.25 * math.sqrt(2.0), rel=1e-8)
    assert data["conditions_hold"] == [True, False, False]
    assert data["certified"] is False
    assert data["initial_state"] == {"q0": [0.0, 0.0], "v0": [0.0, 0.0], "q_hat0": [0.0, 0.0]}
    assert data["gains"]["K1"]["eigmin"] == 30.0 and data["gains"]["Lambda1"]["eigmax"] == 2.0
    # the report: constants, the conditions with numbers, the verdict and advice
    for text in ("m_m = 0.0827636", "Condition 2: k_m > m_M λ_M + η²/2 + c_M v_M + Σ_j (V0/ξ_j)^½",
                 "Verdict: Not certified", "What would help", f"wrote {tmp_path / 'certificate.json'}"):  # fmt: skip
        assert text in out


def test_existing_certificate_is_not_overwritten(tmp_path: Path, capsys) -> None:
    argv = ["certify", "--robot", "paper_arm", "--samples", "100", "--out", str(tmp_path)]
    assert _run(argv, capsys)[0] == 0
    (tmp_path / "certificate.json").write_text("mine", encoding="utf-8")
    rc, _, err = _run(argv, capsys)
    assert rc == 2 and "certificate.json already exists; pass --force" in err
    assert (tmp_path / "certificate.json").read_text(encoding="utf-8") == "mine"
    assert _run([*argv, "--force"], capsys)[0] == 0
    assert json.loads((tmp_path / "certificate.json").read_text(encoding="utf-8"))["robot"] == "two_link_arm"


def test_panda_with_sampled_check(tmp_path: Path, capsys) -> None:
    rc, out, _ = _run(["certify", *PANDA, "--rate", "1000", "--out", str(tmp_path)], capsys)
    assert rc == 0
    data = json.loads((tmp_path / "certificate.json").read_text(encoding="utf-8"))
    assert data["robot"] == "panda" and len(data["joint_names"]) == 7
    assert data["dropped_joints"]["M"] == ["panda_joint1"]
    assert data["certified"] is False
    # the Panda's lightest direction: m_m is a few grams·m², far below m_M
    assert 0.0 < data["m_m"] < 0.01 < 1.0 < data["m_M"]
    sampled = data["sampled_loop"]
    assert sampled["rho"] > 1.0 and not sampled["stable"] and sampled["rate_min"] > 1000.0
    assert "UNSTABLE" in out and "panda_joint7" in out
    # reference and initial state start at the SRDF posture, inside the joint limits
    assert data["initial_state"]["q0"][3] == pytest.approx(-2.35619, abs=1e-5)
    # by hand: from rest at q_d(0), z1 = 0 and z2 = q̃̇ = −q̇_d(0) = −1.25·1, so V0 = z2ᵀ M(q0) z2 (M by
    # Pinocchio's CRBA directly) and v_M = ‖q̇_d(0)‖ = 1.25 √7
    panda = Robot.from_example("panda", locked_joints=PANDA[3:])
    M = pin.crba(panda.model, panda.model.createData(), np.array(data["initial_state"]["q0"]))
    M = np.triu(M) + np.triu(M, 1).T
    z2 = np.full(7, -1.25)
    assert data["V0"] == pytest.approx(z2 @ M @ z2, rel=1e-12)
    assert data["v_M"] == pytest.approx(1.25 * math.sqrt(7.0), rel=1e-8)


def test_gains_trajectory_and_empirical(tmp_path: Path, capsys) -> None:
    argv = ["certify", "--robot", "paper_arm", "--samples", "300", "--trajectory", "paper2",
            "--gains", "Lambda1=1.5,K1=90,L_d=1800", "--empirical", "--empirical-samples", "1",
            "--out", str(tmp_path)]  # fmt: skip
    rc, out, err = _run(argv, capsys)
    assert rc == 0
    assert "empirical region two_link_arm [" in err and "100.0%" in err  # the progress line
    data = json.loads((tmp_path / "certificate.json").read_text(encoding="utf-8"))
    assert data["gains"]["L_d"]["eigmin"] == 1800.0 and data["trajectory"] == "paper2"
    assert data["V0"] == pytest.approx(float(cf.mass_matrix(np.zeros(2)).sum()), rel=1e-12)  # q̇_d(0) = 1
    assert data["certified"] is True and data["max_certified_V0"] > data["V0"]
    emp = json.loads((tmp_path / "empirical.json").read_text(encoding="utf-8"))
    assert len(emp["fraction_converged"]) == 5
    assert (tmp_path / "region.png").stat().st_size > 1000
    assert "Observed region" in out and f"Certified region: V0 < {data['max_certified_V0']:.4g}" in out


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--robot", "nosuch"], "unknown robot 'nosuch'"),
        (["--robot", "paper_arm", "--gains", "K1=-1"], "gain K1 must be positive definite"),
        (["--robot", "paper_arm", "--gains", "K2=1"], "unknown gain 'K2'"),
        (["--robot", "panda", "--lock", "finger"], "cannot lock joint 'finger'"),
        (["--robot", "paper_arm", "--trajectory", "wave"], "unknown trajectory family 'wave'"),
        (["--robot", "paper_arm", "--t-final", "0"], "--t-final must be a positive number"),
        (["--robot", "paper_arm", "--rate", "0"], "--rate must be a positive sampling rate in Hz, got 0.0"),
        (["--robot", "paper_arm", "--rate", "-1000"], "--rate must be a positive sampling rate in Hz, got -1000.0"),
        (["--robot", "paper_arm", "--seed", "-1"], "--seed must be an integer ≥ 0, got -1"),
        (["--robot", "paper_arm", "--empirical", "--empirical-samples", "0"], "--empirical-samples must be a positive"),
        (["--robot", "paper_arm", "--samples", "0"], "--samples must be a positive number of configurations"),
        (
            [*PANDA, "--trajectory", "exponential:delta=3"],
            "certify's reference --trajectory exponential:delta=3: the reference trajectory leaves the "
            "position limits of joint 'panda_joint7'",
        ),
    ],
)
def test_bad_input_is_a_clear_error(argv: list[str], message: str, tmp_path: Path, capsys) -> None:
    rc, _, err = _run(["certify", "--samples", "50", *argv, "--out", str(tmp_path)], capsys)
    assert rc == 2
    assert message in err
    assert not (tmp_path / "certificate.json").exists()
