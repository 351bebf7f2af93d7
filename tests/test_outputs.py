"""Outputs: folders that cannot be written, paths through files, symbolic links in the output
folder, ``~`` in output paths. Each is refused before the simulation, and nothing is written."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from armtrack.cli import build_parser, main
from armtrack.cli.paper import run_paper
from armtrack.errors import ConfigError, OverwriteError
from armtrack.experiment import OUTPUT_FILES, check_outputs, load_experiment

TRACK = ["track", "--robot", "paper_arm", "--trajectory", "paper1", "--t-final", "0.1"]
HEADLINE = "two_link_arm (2 joints)"  # printed when the run starts


@pytest.fixture
def read_only(tmp_path: Path) -> Path:
    """A folder in which no file can be created: mode 0o555, or for root (whom permission
    bits do not stop) a folder of the kernel's /proc file system."""
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        (folder / "probe").touch()
    except OSError:
        yield folder
    else:
        (folder / "probe").unlink()
        yield Path("/proc/self")
    folder.chmod(0o755)


#: why a read-only folder is refused: the probe failed, or (for root, whom permission bits do
#: not stop, the fixture gives a folder of /proc) the kernel's file system
READ_ONLY = r"(it does not accept new files|a file system of the kernel)"


def _listing(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir())


# ---------------------------------------------------------------------- unwritable folders
def test_out_under_proc_is_refused_before_the_run(capsys) -> None:
    with pytest.raises(ConfigError, match=r"cannot create the output folder /proc/x: /proc/x is in /proc, a file"):
        check_outputs("/proc/x")
    assert main([*TRACK, "--out", "/proc/x"]) == 2
    err = capsys.readouterr().err
    assert "error: cannot create the output folder /proc/x" in err and HEADLINE not in err


def test_read_only_folder_is_refused_before_the_run(read_only: Path, capsys) -> None:
    with pytest.raises(ConfigError, match=rf"cannot write to the output folder .*: .*{READ_ONLY}"):
        check_outputs(read_only)
    with pytest.raises(ConfigError, match=rf"cannot create the output folder .*sub.*: .*{READ_ONLY}"):
        check_outputs(read_only / "sub")
    assert main([*TRACK, "--out", str(read_only)]) == 2
    assert HEADLINE not in capsys.readouterr().err
    with pytest.raises(ConfigError, match=rf"cannot write to the output folder .*: .*{READ_ONLY}"):
        run_paper(read_only, cases=(1,), t_final=6.0)


def test_out_below_a_file_is_refused_and_the_file_kept(tmp_path: Path, capsys) -> None:
    blocker = tmp_path / "file.txt"
    blocker.write_text("mine")
    assert main([*TRACK, "--out", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err
    assert f"cannot create the output folder {blocker / 'sub'}: {blocker} is a file, not a folder" in err
    assert HEADLINE not in err
    with pytest.raises(ConfigError, match=r"file.txt is a file, not a folder; choose another with --out DIR"):
        run_paper(blocker / "sub", cases=(1,), t_final=6.0)
    assert blocker.read_text() == "mine" and _listing(tmp_path) == ["file.txt"]


def test_html_into_a_read_only_folder_is_refused_before_the_run(tmp_path: Path, read_only: Path, capsys) -> None:
    pytest.importorskip("meshcat")
    out = tmp_path / "out"
    assert main([*TRACK, "--out", str(out), "--html", str(read_only / "replay.html")]) == 2
    err = capsys.readouterr().err
    assert "cannot write to the folder of the HTML replay" in err and "choose another --html FILE" in err
    assert HEADLINE not in err and not out.exists()


def test_the_write_probe_leaves_nothing_behind(tmp_path: Path) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    assert check_outputs(empty) == empty
    assert check_outputs(tmp_path / "new" / "deeper") == tmp_path / "new" / "deeper"
    assert _listing(empty) == [] and _listing(tmp_path) == ["empty"]


# ---------------------------------------------------------------------- symbolic links
@pytest.mark.parametrize("name", OUTPUT_FILES)
@pytest.mark.parametrize("force", [False, True])
def test_a_dangling_link_in_the_output_folder_is_not_written_through(tmp_path: Path, capsys, name, force) -> None:
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    (out / name).symlink_to(elsewhere / "stolen")
    argv = [*TRACK, "--out", str(out), *(["--force"] if force else [])]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"{out / name} -> {elsewhere / 'stolen'}: is a symbolic link; armtrack does not write through links" in err
    assert _listing(elsewhere) == [] and _listing(out) == [name]  # nothing half-written either


def test_a_link_to_an_existing_file_is_not_replaced_even_with_force(tmp_path: Path) -> None:
    out, target = tmp_path / "out", tmp_path / "precious.json"
    out.mkdir()
    target.write_text("{}")
    (out / "summary.json").symlink_to(target)
    with pytest.raises(OverwriteError, match=r"summary.json -> .*precious.json: is a symbolic link.*even with --force"):
        check_outputs(out, overwrite=True)
    with pytest.raises(OverwriteError, match=r"summary.json -> .*precious.json: is a symbolic link"):
        run_paper(out, cases=(1,), t_final=6.0, overwrite=True)
    assert target.read_text() == "{}"


def test_html_path_that_is_a_link(tmp_path: Path, capsys) -> None:
    pytest.importorskip("meshcat")
    link = tmp_path / "replay.html"
    link.symlink_to(tmp_path / "nowhere.html")
    assert main([*TRACK, "--out", str(tmp_path / "out"), "--html", str(link), "--force"]) == 2
    assert "replay.html -> " in capsys.readouterr().err and not (tmp_path / "nowhere.html").exists()


def test_an_output_folder_that_is_a_dangling_link(tmp_path: Path) -> None:
    (tmp_path / "out").symlink_to(tmp_path / "gone")
    with pytest.raises(ConfigError, match=r"cannot write to the output folder .*out: .*out is a dangling symbolic"):
        check_outputs(tmp_path / "out")
    with pytest.raises(ConfigError, match=r"cannot create the output folder .*sub: .*out is a dangling symbolic link"):
        check_outputs(tmp_path / "out" / "sub")


@pytest.mark.parametrize("force", [False, True])
def test_an_output_folder_that_is_a_link_is_refused_even_with_force(tmp_path: Path, capsys, force) -> None:
    """The folder itself is never written through a link (it would put the files elsewhere);
    the message names the folder to give instead."""
    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "link").symlink_to(real)
    assert main([*TRACK, "--out", str(tmp_path / "link"), *(["--force"] if force else [])]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'link'}: it is a symbolic link (-> {real})" in err
    assert f"give the folder itself ({real})" in err
    assert _listing(real) == [] and HEADLINE not in err
    assert main([*TRACK, "--out", str(real)]) == 0 and _listing(real) == sorted(OUTPUT_FILES)


# ---------------------------------------------------------------------- ~ in output paths
def test_tilde_in_a_toml_output_dir_expands(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    path = tmp_path / "exp.toml"
    path.write_text('[robot]\nexample = "paper_arm"\n[trajectory]\nfamily = "paper1"\n[output]\ndir = "~/results"\n')
    assert load_experiment(path).output_dir == home / "results"


def test_tilde_in_cli_paths_expands(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("HOME", str(tmp_path))
    args = build_parser().parse_args([*TRACK, "--out", "~/out", "--html", "~/r.html"])
    assert (args.out, args.html) == (tmp_path / "out", tmp_path / "r.html")
    assert build_parser().parse_args(["paper", "--out", "~/p"]).out == tmp_path / "p"
    assert os.path.expanduser("~") == str(tmp_path)


@pytest.mark.parametrize("writer", ["csv", "json", "parquet", "figure"])
def test_library_writers_do_not_write_through_links(tmp_path: Path, writer: str) -> None:
    """``SimulationResult.to_csv``/``to_json``/``to_parquet`` and ``save_figure`` called from
    Python: a dangling link is refused even with overwrite=True, the file it points to is not
    created, and an existing file is kept without overwrite=True."""
    from matplotlib.figure import Figure

    from armtrack import Robot, simulate
    from armtrack.plotting import save_figure
    from armtrack.trajectories import paper_case

    res = simulate(Robot.paper_arm(), paper_case(2), t_final=0.01, mode="sampled", check_stability=False)
    suffix = {"csv": ".csv", "json": ".json", "parquet": ".parquet", "figure": ".png"}[writer]

    def write(path: Path, overwrite: bool) -> object:
        if writer == "figure":
            return save_figure(Figure(), path, overwrite=overwrite)
        return getattr(res, f"to_{writer}")(path, overwrite=overwrite)

    target, link = tmp_path / f"elsewhere{suffix}", tmp_path / f"out{suffix}"
    link.symlink_to(target)
    with pytest.raises(OverwriteError, match="is a symbolic link; armtrack does not write through links"):
        write(link, True)
    assert not target.exists()
    kept = tmp_path / f"kept{suffix}"
    kept.write_text("mine")
    with pytest.raises(OverwriteError, match="exists; pass overwrite=True"):
        write(kept, False)
    assert kept.read_text() == "mine"
    write(kept, True)
    assert kept.read_bytes() != b"mine"
