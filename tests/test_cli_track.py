"""``armtrack track`` and ``armtrack run``, in-process through :func:`armtrack.cli.main`: the files
they write (checked against the references written out here), overwrite protection, the
one-line errors, and the HTML replay with ``package://`` meshes."""

from __future__ import annotations

import base64
import csv
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest

from armtrack.cli import main
from armtrack.experiment import OUTPUT_FILES
from armtrack.models import planar_arm

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"
PANDA_DEFAULT = np.array([0.0, -0.785398, 0.0, -2.35619, 0.0, 1.5707, 0.785398])  # panda.srdf "default"
PANDA_JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
FIELDS = ("q", "q_ref", "v", "v_hat", "tau")
PAPER_FAST = ["track", "--robot", "paper_arm", "--trajectory", "paper2", "--t-final", "0.5"]

#: a tetrahedron, ASCII STL: the mesh of the test arm's first link
TETRAHEDRON_STL = (
    "solid tet\n"
    + "".join(
        f"facet normal 0 0 0\n outer loop\n{''.join(f'  vertex {v}' + chr(10) for v in face)} endloop\nendfacet\n"
        for face in (
            ("0 0 0", "1 0 0", "0 1 0"),
            ("0 0 0", "0 0 1", "1 0 0"),
            ("0 0 0", "0 1 0", "0 0 1"),
            ("1 0 0", "0 0 1", "0 1 0"),
        )
    )
    + "endsolid tet\n"
)


def _read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


def _column(header: list[str], table: np.ndarray, field: str, joint: str) -> np.ndarray:
    return table[:, header.index(f"{field}[{joint}]")]


def _one_line_error(capsys: pytest.CaptureFixture[str], command: str) -> str:
    captured = capsys.readouterr()
    lines = [line for line in captured.err.splitlines() if line.strip()]
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"armtrack {command}: error: ")
    assert captured.out == ""
    return lines[0]


@pytest.fixture
def mesh_arm(tmp_path: Path) -> tuple[Path, Path]:
    """A two-link arm whose first link is a ``package://my_arm/meshes/link.stl`` mesh: (URDF, package dir)."""
    packages = tmp_path / "packages"
    (packages / "my_arm" / "meshes").mkdir(parents=True)
    (packages / "my_arm" / "meshes" / "link.stl").write_text(TETRAHEDRON_STL)
    text = planar_arm(2).replace(
        '<cylinder radius="0.025" length="0.5"/>',
        '<mesh filename="package://my_arm/meshes/link.stl" scale="0.05 0.05 0.5"/>',
        1,
    )
    assert "package://my_arm" in text
    urdf = tmp_path / "arm.urdf"
    urdf.write_text(text)
    return urdf, packages


# ---------------------------------------------------------------------- track
def test_track_panda_writes_the_documented_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "panda"
    argv = [
        "track",
        "--robot",
        "panda",
        "--lock",
        "panda_finger_joint1=0.02",
        "--lock",
        "panda_finger_joint2=0.02",  # the mimic joint must follow its leader
        "--trajectory",
        "sinusoid:amplitude=0.2,frequency=0.25",
        "--q0",
        "offset:0.05",
        "--t-final",
        "2",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "100.0%" in captured.err  # the progress line
    assert "max ‖q − q_d‖ over t ≥ 1 s" in captured.out
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_FILES)

    header, table = _read_csv(out / "trajectory.csv")
    assert header == ["t"] + [f"{f}[{j}]" for j in PANDA_JOINTS for f in FIELDS]
    t = table[:, 0]
    np.testing.assert_allclose(t, np.arange(201) * 0.01, atol=1e-12)  # every 0.01 s from 0 to 2 s
    for k, joint in enumerate(PANDA_JOINTS):  # q_d = SRDF posture + 0.2 sin(2π · 0.25 t)
        q_ref = _column(header, table, "q_ref", joint)
        np.testing.assert_allclose(q_ref, PANDA_DEFAULT[k] + 0.2 * np.sin(0.5 * np.pi * t), atol=1e-8)
        q = _column(header, table, "q", joint)
        assert q[0] - q_ref[0] == pytest.approx(0.05, abs=1e-8)  # the offset start
        assert abs(q[-1] - q_ref[-1]) < 0.05  # and the error shrinks

    summary = json.loads((out / "summary.json").read_text())
    robot = summary["settings"]["robot"]
    assert robot["locked"] == {"panda_finger_joint1": 0.02, "panda_finger_joint2": 0.02}
    assert robot["joint_names"] == PANDA_JOINTS and robot["nv"] == 7
    assert summary["settings"]["trajectory"]["spec"] == {"family": "sinusoid", "amplitude": "0.2", "frequency": "0.25"}
    assert set(summary["metrics"]) >= {"max_tracking_error", "max_velocity_error", "peak_torque", "settle_time"}
    assert summary["files"] == list(OUTPUT_FILES)
    for png in ("tracking.png", "errors.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_track_sampled_with_mass_scaled_gains(tmp_path: Path) -> None:
    argv = [*PAPER_FAST, "--mode", "sampled", "--rate", "500", "--gains", "Lambda1=2,K1=mdiag:30,L_d=20"]
    assert main([*argv, "--out", str(tmp_path)]) == 0
    settings = json.loads((tmp_path / "summary.json").read_text())["settings"]
    assert settings["simulation"]["rate"] == 500.0
    assert settings["gains"]["given"]["K1"] == "mdiag:30"
    # q0 = q_d(0) = 0: M22(0) = m2 lc2² + I2 = 5 · 0.25² + 0.104 (Table 1)
    assert settings["gains"]["K1"][1][1] == pytest.approx(30 * (5 * 0.25**2 + 0.104), rel=1e-12)
    assert settings["gains"]["L_d"] == [[20.0, 0.0], [0.0, 20.0]]
    _, table = _read_csv(tmp_path / "trajectory.csv")
    assert table.shape == (51, 11)


def test_default_output_folder(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(PAPER_FAST) == 0
    assert sorted(p.name for p in (tmp_path / "armtrack-out" / "two_link_arm").iterdir()) == sorted(OUTPUT_FILES)


# ---------------------------------------------------------------------- run
def test_run_the_paper_example(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", str(EXAMPLES / "paper_arm.toml"), "--out", str(tmp_path)]) == 0
    assert "max ‖q − q_d‖ over t ≥ 5 s" in capsys.readouterr().out
    header, table = _read_csv(tmp_path / "trajectory.csv")
    t = table[:, 0]
    assert t[-1] == pytest.approx(10.0)
    for joint in ("joint1", "joint2"):
        np.testing.assert_allclose(_column(header, table, "q_ref", joint), np.sin(t), atol=1e-9)  # Case 2
    metrics = json.loads((tmp_path / "summary.json").read_text())["metrics"]
    assert metrics["settle_time"] == 5.0
    # q(0) = q_d(0) = 0 but q̇(0) = 0 ≠ q̇_d(0) = 1 rad/s: a transient of order 0.1 rad that
    # decays like e^(−λ t) with λ ≈ λ(Λ1) = 2 1/s, so ~0.1 · e^(−10) ≈ 5e-6 rad from t = 5 s
    assert metrics["max_tracking_error"] < 1e-5
    assert metrics["max_velocity_error"] < 1e-4


def test_refuses_to_overwrite_without_force(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = [*PAPER_FAST, "--out", str(tmp_path)]
    assert main(argv) == 0
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    capsys.readouterr()
    assert main(argv) == 2
    line = _one_line_error(capsys, "track")
    assert "already exist" in line and "--force" in line and "--out" in line
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before
    assert main(["run", str(EXAMPLES / "paper_arm.toml"), "--out", str(tmp_path)]) == 2
    assert "--force" in _one_line_error(capsys, "run")
    assert main([*argv, "--force"]) == 0


# ---------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    ("argv", "match"),
    [
        (["--trajectory", "sinus"], r"unknown trajectory family 'sinus'.*valid families: paper1, paper2, sinusoid"),
        (["--trajectory", "sinusoid:amp=1"], r"unknown key 'amp'.*valid keys: offset, amplitude, frequency, phase"),
        (["--trajectory", "sinusoid:amplitude=1;2;3"], r"3 values given, but robot 'two_link_arm' has 2 moving"),
        (["--trajectory", "sinusoid:amplitude=4"], r"leaves the position limits of joint 'joint1'"),
        (["--trajectory", "paper2", "--gains", "K=3"], r"unknown gain 'K' \(did you mean 'K1'\?\)"),
        (["--trajectory", "paper2", "--q0", "0.1;0.2;0.3"], r"q0: 3 values given"),
        (["--trajectory", "paper2", "--lock", "elbow"], r"cannot lock any"),
        (["--trajectory", "paper2", "--mode", "sampled", "--rate", "30", "--t-final", "1.05"], r"t_final = 1\.05 s"),
    ],
)
def test_errors_are_one_line_with_exit_code_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], match: str
) -> None:
    out = tmp_path / "out"
    assert main(["track", "--robot", "paper_arm", *argv, "--out", str(out)]) == 2
    line = _one_line_error(capsys, "track")
    assert re.search(match, line), line
    assert not out.exists()  # refused before anything ran


def test_errors_of_other_robots_and_files(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["track", "--robot", "pandas", "--trajectory", "paper2"]) == 2
    assert "unknown robot 'pandas' (did you mean 'panda'?)" in _one_line_error(capsys, "track")
    argv = ["track", "--robot", "ur5", "--lock", "wrist", "--trajectory", "paper2"]
    assert main(argv) == 2
    assert "cannot lock joint 'wrist'" in _one_line_error(capsys, "track")
    assert main(["track", "--urdf", str(tmp_path / "no.urdf"), "--trajectory", "paper2"]) == 2
    assert "URDF file not found" in _one_line_error(capsys, "track")
    assert main(["run", str(tmp_path / "nope.toml")]) == 2
    assert "experiment file not found" in _one_line_error(capsys, "run")
    (tmp_path / "bad.toml").write_text('[robot]\nexample = "paper_arm"\n[trajectory]\nfamily = "paper2"\n[simulaton]\n')
    assert main(["run", str(tmp_path / "bad.toml")]) == 2
    assert "bad.toml: top level of the file: unknown section [simulaton]" in _one_line_error(capsys, "run")


def test_argument_errors_and_help(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["track", "--robot", "panda"])  # --trajectory is required
    assert info.value.code == 2
    with pytest.raises(SystemExit) as info:
        main(["track", "--help"])
    assert info.value.code == 0
    text = capsys.readouterr().out
    for needle in ("paper1", "quintic", "spline:csv=waypoints.csv", "K1=mdiag:", "offset:X", "--package-dir"):
        assert needle in text
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    assert "[initial_state]" in capsys.readouterr().out


# ---------------------------------------------------------------------- meshes and the HTML replay
def test_html_replay_resolves_package_meshes(tmp_path: Path, mesh_arm: tuple[Path, Path]) -> None:
    pytest.importorskip("armtrack.viz")
    urdf, packages = mesh_arm
    html = tmp_path / "replay.html"
    argv = ["track", "--urdf", str(urdf), "--package-dir", str(packages), "--trajectory", "paper2"]
    assert main([*argv, "--t-final", "0.3", "--out", str(tmp_path / "out"), "--html", str(html)]) == 0
    text = html.read_text()
    assert "<html" in text.lower()
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(OUTPUT_FILES)
    # the page carries the STL file itself as link 1 of the robot (and of its ghost)
    for node in ("robot", "reference"):
        (geometry,) = _scene_objects(text)[f"/meshcat/{node}/visuals/link1_0"]["geometries"]
        assert geometry["format"] == "stl"
        assert bytes(geometry["data"].data).decode() == TETRAHEDRON_STL


def _scene_objects(document: str) -> dict[str, dict]:
    """path → object of the meshcat ``set_object`` commands embedded (base64 msgpack) in a page."""
    import umsgpack

    blobs = re.findall(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", document)
    commands = [umsgpack.unpackb(base64.b64decode(blob)) for blob in blobs]
    return {c["path"]: c["object"] for c in commands if c["type"] == "set_object"}


def test_html_path_that_cannot_be_written_is_refused_before_the_run(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert main([*PAPER_FAST, "--out", str(out), "--html", str(tmp_path / "missing" / "replay.html")]) == 2
    assert "the folder" in _one_line_error(capsys, "track") and not out.exists()
    (tmp_path / "folder.html").mkdir()
    assert main([*PAPER_FAST, "--out", str(out), "--html", str(tmp_path / "folder.html"), "--force"]) == 2
    assert "is a folder; give a file name" in _one_line_error(capsys, "track") and not out.exists()


def test_missing_package_dir_is_refused(tmp_path: Path, mesh_arm: tuple[Path, Path], capsys) -> None:
    urdf, _ = mesh_arm
    argv = ["track", "--urdf", str(urdf), "--package-dir", str(tmp_path / "nope"), "--trajectory", "paper2"]
    assert main([*argv, "--out", str(tmp_path / "out")]) == 2
    line = _one_line_error(capsys, "track")
    assert f"{tmp_path / 'nope'} is not a folder" in line and "--package-dir" in line


def test_missing_package_dir_is_reported_before_the_run(
    tmp_path: Path, mesh_arm: tuple[Path, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    pytest.importorskip("armtrack.viz")
    urdf, _ = mesh_arm
    out = tmp_path / "out"
    argv = [
        "track",
        "--urdf",
        str(urdf),
        "--trajectory",
        "paper2",
        "--out",
        str(out),
        "--html",
        str(tmp_path / "r.html"),
    ]
    assert main(argv) == 2
    line = _one_line_error(capsys, "track")
    assert "package://my_arm/meshes/link.stl" in line and "package_dirs" in line and "--package-dir" in line
    assert not out.exists() and not (tmp_path / "r.html").exists()


def test_existing_html_is_refused_before_the_run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    html = tmp_path / "replay.html"
    html.write_text("mine")
    assert main([*PAPER_FAST, "--out", str(tmp_path / "out"), "--html", str(html)]) == 2
    assert "replay.html already exists" in _one_line_error(capsys, "track")
    assert html.read_text() == "mine" and not (tmp_path / "out").exists()


def test_spline_csv_from_the_command_line(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)  # a relative csv= path is taken from the current directory
    Path("wp.csv").write_text("t,joint2,joint1\n0,0,0\n1,0.5,-0.5\n")
    assert main(["track", "--robot", "paper_arm", "--trajectory", "spline:csv=wp.csv", "--t-final", "1"]) == 0
    header, table = _read_csv(tmp_path / "armtrack-out" / "two_link_arm" / "trajectory.csv")
    assert _column(header, table, "q_ref", "joint1")[-1] == pytest.approx(-0.5, abs=1e-9)
    assert _column(header, table, "q_ref", "joint2")[-1] == pytest.approx(0.5, abs=1e-9)
    # clamped cubic through (0, 0) and (1, 0.5): q(t) = 0.5 (3t² − 2t³); at t = 0.5 s: 0.25
    mid = int(np.argmin(np.abs(table[:, 0] - 0.5)))
    assert _column(header, table, "q_ref", "joint2")[mid] == pytest.approx(0.25, abs=1e-9)
    assert math.isclose(table[mid, 0], 0.5)
