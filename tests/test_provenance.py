"""Every result file records where its numbers came from (issue 13, §1)."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pinocchio as pin
import scipy

import armtrack
from armtrack.cli import main
from armtrack.io.provenance import command_line, file_sha256, provenance
from armtrack.models import paper_arm_urdf


def _expected_sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _check(entry: dict, argv: list[str], seed) -> None:
    assert entry["armtrack"] == armtrack.__version__
    assert entry["pinocchio"] == pin.__version__
    assert entry["numpy"] == np.__version__
    assert entry["scipy"] == scipy.__version__
    assert entry["robot_file_sha256"] == _expected_sha(paper_arm_urdf())
    assert entry["seed"] == seed
    assert entry["command_line"] == " ".join(["armtrack", *argv])


def test_paper_summary_records_versions_urdf_hash_and_command(tmp_path, capsys):
    argv = ["paper", "--out", str(tmp_path), "--case", "1", "--t-final", "6"]
    assert main(argv) == 0
    _check(json.loads((tmp_path / "summary.json").read_text())["provenance"], argv, None)


def test_track_summary_records_provenance(tmp_path, capsys):
    argv = ["track", "--robot", "paper_arm", "--trajectory", "paper2", "--t-final", "1", "--out", str(tmp_path)]
    assert main(argv) == 0
    _check(json.loads((tmp_path / "summary.json").read_text())["provenance"], argv, None)


def test_certify_records_its_seed(tmp_path, capsys):
    argv = ["certify", "--robot", "paper_arm", "--samples", "200", "--seed", "7", "--out", str(tmp_path)]
    assert main(argv) == 0
    _check(json.loads((tmp_path / "certificate.json").read_text())["provenance"], argv, 7)


def test_helpers_quote_arguments_and_survive_a_missing_file(tmp_path):
    assert command_line(["/usr/bin/armtrack", "track", "--trajectory", "sinusoid:amplitude=0.1;0.2"]) == (
        "armtrack track --trajectory 'sinusoid:amplitude=0.1;0.2'"
    )
    assert file_sha256(tmp_path / "missing.urdf") is None
    assert provenance()["robot_file"] is None
