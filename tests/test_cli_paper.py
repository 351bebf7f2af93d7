"""``armtrack paper`` and the plotting helpers it uses.

The command is run in-process through :func:`armtrack.cli.main` (and once as the installed
console script); its files are checked against the paper's references written out here.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import re
import shutil
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

from armtrack import plotting
from armtrack.cli import main
from armtrack.cli.paper import run_paper
from armtrack.errors import ConfigError, OverwriteError, UnknownNameError
from armtrack.models import closed_form as cf
from armtrack.simulation import SimulationResult

# on one worker (`make test` distributes with --dist loadgroup, one test at a time otherwise):
# `armtrack paper` runs once (its module fixture), not once per worker
pytestmark = pytest.mark.xdist_group("cli_paper")

T_FINAL = 6.0
HEADER = [
    "t",
    *(f"{f}[{j}]" for j in ("joint1", "joint2") for f in ("q", "q_ref", "v", "v_hat", "tau")),
]
CASE1_FILES = {"case1.csv", "fig1.png", "fig2.png", "case1_error_norm.png", "case1_torque.png"}
CASE2_FILES = {"case2.csv", "fig3.png", "fig4.png", "case2_error_norm.png", "case2_torque.png"}
METRIC_KEYS = {
    "settle_time",
    "max_tracking_error",
    "rms_tracking_error",
    "max_velocity_error",
    "convergence_rate",
    "fit_window",
    "peak_torque",
}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _png_size(path: Path) -> tuple[int, int]:
    """(width, height) in pixels from a PNG's IHDR chunk."""
    head = path.read_bytes()[:24]
    assert head[:8] == PNG_SIGNATURE and head[12:16] == b"IHDR"
    return struct.unpack(">II", head[16:24])


def _read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    return rows[0], np.array(rows[1:], dtype=float)


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, int, str]:
    """``armtrack paper --out DIR --t-final 6`` into a folder holding a foreign file and a stale
    ``case1.csv`` of an earlier run (its header is the command's, its one row is not)."""
    out = tmp_path_factory.mktemp("paper")
    (out / "notes.txt").write_text("my notes\n")
    (out / "case1.csv").write_text(",".join(HEADER) + "\n" + ",".join(["9"] * len(HEADER)) + "\n")
    stdout = io.StringIO()
    with contextlib.redirect_stdout(stdout):
        code = main(["paper", "--out", str(out), "--t-final", str(T_FINAL)])
    return out, code, stdout.getvalue()


def test_exit_code_and_files(paper_run: tuple[Path, int, str]) -> None:
    out, code, _ = paper_run
    assert code == 0
    assert {p.name for p in out.iterdir()} == CASE1_FILES | CASE2_FILES | {"summary.json", "notes.txt"}


def test_foreign_file_untouched(paper_run: tuple[Path, int, str]) -> None:
    out, _, _ = paper_run
    assert (out / "notes.txt").read_text() == "my notes\n"


def test_figures_carry_the_armtrack_stamp(paper_run: tuple[Path, int, str], tmp_path: Path) -> None:
    out, _, _ = paper_run
    assert all(plotting.saved_by_armtrack(out / name) for name in ("fig1.png", "fig2.png", "fig3.png", "fig4.png"))
    # a PNG saved by plain matplotlib, a non-PNG and a missing file are not armtrack's
    fig = Figure()
    fig.add_subplot().plot([0, 1], [1, 0])
    fig.savefig(tmp_path / "other.png")
    assert _png_size(tmp_path / "other.png")[0] > 0
    assert not plotting.saved_by_armtrack(tmp_path / "other.png")
    assert not plotting.saved_by_armtrack(out / "case1.csv")
    assert not plotting.saved_by_armtrack(tmp_path / "missing.png")


@pytest.mark.parametrize("name", ["fig1.png", "case2.csv", "summary.json"])
def test_files_it_did_not_write_are_kept(paper_run: tuple[Path, int, str], tmp_path: Path, name: str) -> None:
    """A user's file that has one of the command's names stops the run before anything is
    written; ``overwrite=True`` (``--force``) replaces it. Files of an earlier run are replaced."""
    out = tmp_path / "out"
    shutil.copytree(paper_run[0], out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    (out / name).write_text("mine\n")
    with pytest.raises(
        OverwriteError, match=rf"holds \['{re.escape(name)}'\], which armtrack paper did not write.*--force"
    ):
        run_paper(out, t_final=T_FINAL)
    assert (out / name).read_text() == "mine\n"
    assert all((out / n).read_bytes() == b for n, b in before.items() if n != name)  # nothing rewritten
    run_paper(out, cases=(1,) if name == "fig1.png" else (2,), t_final=T_FINAL, overwrite=True)
    assert (out / name).read_text(errors="replace") != "mine\n"


def test_force_flag(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "fig3.png").write_text("mine\n")
    assert main(["paper", "--out", str(tmp_path), "--case", "2", "--t-final", str(T_FINAL)]) == 2
    assert "did not write" in capsys.readouterr().err and (tmp_path / "fig3.png").read_text() == "mine\n"
    assert main(["paper", "--out", str(tmp_path), "--case", "2", "--t-final", str(T_FINAL), "--force"]) == 0
    assert plotting.saved_by_armtrack(tmp_path / "fig3.png")


@pytest.mark.parametrize("case", [1, 2])
def test_csv_columns_grid_and_reference(paper_run: tuple[Path, int, str], case: int) -> None:
    out, _, _ = paper_run
    header, table = _read_csv(out / f"case{case}.csv")
    assert header == HEADER
    t = table[:, 0]
    assert len(t) == 601  # 0, 0.01, …, 6.00
    np.testing.assert_allclose(t, np.arange(601) * 0.01, rtol=0, atol=1e-9)
    expected = 1.25 - 1.25 * np.exp(-t) if case == 1 else np.sin(t)
    for j in range(2):
        np.testing.assert_allclose(table[:, HEADER.index(f"q_ref[joint{j + 1}]")], expected, rtol=1e-9, atol=1e-10)
    # the run starts at rest at 0 and tracks: |q − q_d| small after 5 s
    q = table[:, [HEADER.index("q[joint1]"), HEADER.index("q[joint2]")]]
    np.testing.assert_array_equal(q[0], [0.0, 0.0])
    assert np.abs(q[t >= 5.0] - expected[t >= 5.0, None]).max() < 1e-4


def test_figures_are_pngs(paper_run: tuple[Path, int, str]) -> None:
    out, _, _ = paper_run
    for name in sorted(CASE1_FILES | CASE2_FILES):
        if name.endswith(".png"):
            width, height = _png_size(out / name)
            assert 600 <= width <= 3000 and 400 <= height <= 2000, (name, width, height)
            assert (out / name).stat().st_size > 10_000  # curves, labels and text, not an empty canvas


def test_summary(paper_run: tuple[Path, int, str]) -> None:
    out, _, _ = paper_run
    summary = json.loads((out / "summary.json").read_text())
    settings = summary["settings"]
    assert settings["mode"] == "continuous" and settings["t_final"] == T_FINAL
    assert settings["gains"] == {
        "Lambda1": [[2.0, 0.0], [0.0, 2.0]],
        "K1": [[30.0, 0.0], [0.0, 30.0]],
        "L_d": [[30.0, 0.0], [0.0, 30.0]],
    }
    assert settings["initial_state"] == {"q0": [0.0, 0.0], "v0": [0.0, 0.0], "q_hat0": [0.0, 0.0]}
    assert settings["solver"] == {"method": "DOP853", "rtol": 1e-10, "atol": 1e-10}
    assert set(summary["cases"]) == {"1", "2"}
    for entry in summary["cases"].values():
        m = entry["metrics"]
        assert set(m) == METRIC_KEYS
        assert m["settle_time"] == 5.0
        assert m["max_tracking_error"] < 1e-4 and m["max_velocity_error"] < 1e-3
        assert m["convergence_rate"] > 0.0
        assert set(m["peak_torque"]) == {"joint1", "joint2"}
        assert entry["wall_time_s"] > 0.0
    assert summary["wall_time_s"] > 0.0


def test_summary_carries_the_certificate_of_the_paper_gains(paper_run: tuple[Path, int, str]) -> None:
    # Case 1 from rest at q = q̂ = 0: z1 = 0, z2 = q̃̇ = −q̇_d(0) = −1.25 (1, 1), so by eq. (16)
    # V0 = z2ᵀ M(0) z2 = 1.25² · (sum of the entries of the closed-form M at q2 = 0).
    out, _, printed = paper_run
    cert = json.loads((out / "summary.json").read_text())["certificate"]
    assert cert["case1"]["V0"] == pytest.approx(1.25**2 * cf.mass_matrix(np.zeros(2)).sum(), rel=1e-12)
    assert cert["gains"] == {"Lambda1": 2.0, "K1": 30.0, "L_d": 30.0}
    for case in ("case1", "case2"):
        assert len(cert[case]["beta"]) == 3 and len(cert[case]["conditions_hold"]) == 3
        assert cert[case]["certified"] is False  # K1 = 30 is far below what condition 2 asks
    assert "Not certified" in cert["verdict"]
    # printed condition by condition, with the margins and the gain each failing condition needs
    for case in ("1", "2"):
        c = cert[f"case{case}"]
        assert f"  Case {case} (V0 = {c['V0']:.4g}, v_M = {c['v_M']:.4g} rad/s): not certified" in printed
        assert f"    condition 2: fails, margin {c['margins'][1]:.4g} (needs k_m ≥ {c['k_m_required']:.4g}" in printed


def test_printed_table(paper_run: tuple[Path, int, str]) -> None:
    out, _, printed = paper_run
    lines = printed.splitlines()
    assert lines[0].split()[0] == "case" and "rate λ [1/s]" in lines[0] and "peak|τ| joint2 [N·m]" in lines[0]
    summary = json.loads((out / "summary.json").read_text())
    row1 = lines[2].split()
    assert row1[0] == "1"
    assert float(row1[1]) == pytest.approx(summary["cases"]["1"]["metrics"]["max_tracking_error"], rel=1e-3)
    assert lines[3].split()[0] == "2"


def test_case_1_only_via_console_script(tmp_path: Path) -> None:
    """The installed ``armtrack`` script; ``--case 1`` writes case-1 files and the summary only."""
    script = Path(sys.executable).with_name("armtrack")
    exe = str(script) if script.exists() else shutil.which("armtrack")
    if exe is None:
        pytest.skip("the armtrack console script is not installed next to this Python")
    done = subprocess.run(
        [exe, "paper", "--out", str(tmp_path), "--case", "1", "--t-final", str(T_FINAL)],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert {p.name for p in tmp_path.iterdir()} == CASE1_FILES | {"summary.json"}
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert set(summary["cases"]) == {"1"}
    assert "case 1 (continuous)" in done.stderr  # the progress line


def test_sampled_mode(tmp_path: Path) -> None:
    summary = run_paper(tmp_path, cases=(2,), t_final=T_FINAL, mode="sampled", rate=1000.0)
    assert summary["settings"]["mode"] == "sampled"
    assert summary["settings"]["solver"]["rate"] == 1000.0
    assert {p.name for p in tmp_path.iterdir()} == CASE2_FILES | {"summary.json"}
    header, table = _read_csv(tmp_path / "case2.csv")
    assert header == HEADER and len(table) == 601
    m = summary["cases"]["2"]["metrics"]
    assert m["max_tracking_error"] < 2e-3
    # At 1 kHz ‖z1‖ decays to a sampling floor of a few 1e-4 rad by t ≈ 3 s and stays there;
    # the rate is fitted on the decay before it: near Λ1 = 2 1/s (the slow mode ż1 = −Λ1 z1 + z2),
    # not the ≈ 0.5 1/s of a line drawn through the floor.
    assert 1.8 < m["convergence_rate"] < 3.0
    assert m["fit_window"][1] < 3.5


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"cases": (3,)}, r"cases must be a non-empty selection of \(1, 2\)"),
        ({"mode": "foo"}, "mode must be one of"),
        ({"t_final": 4.0}, "longer than the 5 s"),
        ({"t_final": 6.005}, r"multiple of the CSV spacing 0\.01 s"),
        ({"mode": "sampled", "rate": 333.0}, "period divides the CSV spacing"),
    ],
)
def test_bad_settings_write_nothing(tmp_path: Path, kwargs: dict, match: str) -> None:
    out = tmp_path / "out"
    with pytest.raises(ConfigError, match=match):
        run_paper(out, **kwargs)
    assert not out.exists()


def test_cli_error_is_one_line(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["paper", "--out", str(tmp_path / "out"), "--t-final", "-1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("armtrack paper: error: t_final must be longer than") and "\n" not in err


# ---------------------------------------------------------------------- plotting helpers
@pytest.fixture(scope="module")
def result(paper_run: tuple[Path, int, str]) -> SimulationResult:
    """A small result rebuilt from the command's CSV (the plots only read fields)."""
    out, _, _ = paper_run
    _, table = _read_csv(out / "case2.csv")
    cols = {name: table[:, i] for i, name in enumerate(HEADER)}

    def pair(f: str) -> np.ndarray:
        return np.stack([cols[f"{f}[joint1]"], cols[f"{f}[joint2]"]], axis=1)

    return SimulationResult(
        t=cols["t"],
        q=pair("q"),
        v=pair("v"),
        q_hat=pair("q"),
        v_hat=pair("v_hat"),
        q_ref=pair("q_ref"),
        v_ref=pair("v"),
        a_ref=pair("v"),
        tau=pair("tau"),
        joint_names=("joint1", "joint2"),
    )


@pytest.mark.parametrize(
    ("fn", "ylabel", "n_lines"),
    [
        (plotting.plot_tracking, "$q$ [rad]", 4),
        (plotting.plot_velocity_error, "[rad/s]", 2),
        (plotting.plot_tracking_error, "[rad]", 2),
        (plotting.plot_torque, "[N·m]", 2),
    ],
)
def test_plot_helpers_into_one_axes_label_and_draw(result: SimulationResult, fn, ylabel: str, n_lines: int) -> None:
    fig = Figure()
    ax = fig.add_subplot()
    assert fn(result, ax=ax, title="my title") is fig
    assert ax.get_xlabel() == "$t$ [s]" and ylabel in ax.get_ylabel() and ax.get_title() == "my title"
    curves = [line for line in ax.get_lines() if len(line.get_xdata()) == len(result.t)]
    assert len(curves) == n_lines
    assert ax.get_legend() is not None


@pytest.mark.parametrize(
    ("fn", "ylabel"), [(plotting.plot_tracking, "$q$ [rad]"), (plotting.plot_torque, r"$\tau$ [N·m]")]
)
def test_one_panel_per_joint_and_one_title(result: SimulationResult, fn, ylabel: str) -> None:
    fig = fn(result, title="my title")
    assert [ax.get_ylabel() for ax in fig.axes] == [f"joint1\n{ylabel}", f"joint2\n{ylabel}"]
    assert fig.get_suptitle() == "my title" and all(ax.get_title() == "" for ax in fig.axes)
    assert fig.axes[-1].get_xlabel() == "$t$ [s]"


def test_plot_tracking_draws_each_joint_in_its_own_panel(result: SimulationResult) -> None:
    fig = plotting.plot_tracking(result)
    for i, ax in enumerate(fig.axes):
        actual, desired = ax.get_lines()
        assert desired.get_linestyle() == ":" and actual.get_linestyle() == "-"
        np.testing.assert_array_equal(desired.get_ydata(), result.q_ref[:, i])
        np.testing.assert_array_equal(actual.get_ydata(), result.q[:, i])
    (legend,) = fig.legends  # one legend for the figure, two entries
    assert [t.get_text() for t in legend.get_texts()] == ["actual $q$", "desired $q_d$"]


def test_velocity_error_shows_the_transient_and_a_log_view(result: SimulationResult) -> None:
    fig = plotting.plot_velocity_error(result)
    early, whole = fig.axes
    assert whole.get_yscale() == "log" and early.get_yscale() == "linear"
    err = result.velocity_error
    # the transient window ends 1.5x after the last sample where an error exceeds 1 % of its peak
    above = (np.abs(err) > 0.01 * np.abs(err).max(axis=0)).any(axis=1)
    t_last = result.t[np.flatnonzero(above)[-1]]
    expected_end = min(result.t[-1], max(0.5, 1.5 * t_last))
    line = early.get_lines()[0]
    assert line.get_xdata()[-1] <= expected_end + 1e-12
    assert line.get_xdata()[-1] >= expected_end - (result.t[1] - result.t[0])
    abs_err = np.abs(err[:, 1])
    np.testing.assert_allclose(whole.get_lines()[1].get_ydata(), np.where(abs_err > 0, abs_err, np.nan))


def test_save_figure_in_each_format_is_recognised(result: SimulationResult, tmp_path: Path) -> None:
    for fmt in plotting.FORMATS:
        path = plotting.save_figure(plotting.plot_torque(result), tmp_path / f"torque.{fmt}")
        assert plotting.saved_by_armtrack(path), fmt
    (tmp_path / "other.svg").write_text("<svg></svg>")
    assert not plotting.saved_by_armtrack(tmp_path / "other.svg")
    with pytest.raises(ConfigError, match="figure format must be one of png, pdf, svg, got 'jpg'"):
        plotting.figure_name("fig1", "jpg")


def test_plot_into_given_axes_and_log_norm(result: SimulationResult) -> None:
    fig = Figure()
    ax = fig.add_subplot()
    assert plotting.plot_tracking_error(result, ax=ax, log=True) is fig
    assert ax.get_yscale() == "log"
    (line,) = ax.get_lines()
    expected = np.linalg.norm(result.tracking_error, axis=1)
    np.testing.assert_allclose(line.get_ydata(), np.where(expected > 0, expected, np.nan))


def test_overview_and_save(result: SimulationResult, tmp_path: Path) -> None:
    fig = plotting.plot_overview(result, title="overview")
    assert len(fig.axes) == 4
    path = plotting.save_figure(fig, tmp_path / "overview.png")
    width, height = _png_size(path)  # 12 × 8 in at 150 dpi, trimmed/extended to the drawing
    assert abs(width - 1800) < 100 and abs(height - 1200) < 100
    with pytest.raises(OverwriteError, match="exists; pass overwrite=True"):
        plotting.save_figure(fig, path)
    plotting.save_figure(fig, path, overwrite=True)
    with pytest.raises(ConfigError, match=r"ending in \.png, \.pdf, \.svg, got '.*overview\.jpg'"):
        plotting.save_figure(fig, tmp_path / "overview.jpg")


def test_unknown_joint(result: SimulationResult) -> None:
    with pytest.raises(
        UnknownNameError, match=r"unknown joint 'elbow'; the result's joints are \['joint1', 'joint2'\]"
    ):
        plotting.plot_torque(result, joints=["elbow"])
    with pytest.raises(UnknownNameError, match="joint index 5 is out of range"):
        plotting.plot_torque(result, joints=[5])
    with pytest.raises(ConfigError, match="selects no joint"):
        plotting.plot_torque(result, joints=[])


def test_unwritable_output_folder(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(ConfigError, match="cannot create the output folder"):
        run_paper(blocker / "sub", t_final=T_FINAL)


def test_plotting_does_not_touch_pyplot() -> None:
    code = (
        "import sys; from armtrack import plotting; from armtrack.cli import paper; "
        "print('matplotlib.pyplot' in sys.modules)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "False"
