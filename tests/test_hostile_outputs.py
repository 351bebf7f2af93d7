"""One output-folder policy for every command, under hostile output paths (issue 22, classes 4,
5, 10, 11 and 12): a folder under /proc, below a file, read-only or with a 300-character name;
a symbolic link at the folder or at any file a command writes (dangling or not, even with
--force); a second command into a folder in use; a kill -9 in the middle of a write; a full disk.

Each refusal is checked for its error and message, for coming before any work (nothing was
simulated, measured or connected to: the command's own first line of work is absent), and for
leaving every file outside the output folder as it was (:func:`snapshot` of the whole test
folder, names and bytes, before and after).
"""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import armtrack
from armtrack.cli import main
from armtrack.errors import ConfigError, FolderInUseError, OutputError, OverwriteError
from armtrack.experiment import output_files
from armtrack.io import outputs
from armtrack.io.folder import LOCK, TMP_SUFFIX, OutputFolder

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "PYTHONPATH": str(Path(armtrack.__file__).parents[1])}
EXPERIMENT = """\
[robot]
example = "paper_arm"
[trajectory]
family = "paper1"
[simulation]
t_final = 0.2
settle_time = 0.1
"""
STUDY = """\
base = "exp.toml"
[sweep]
chunk = 1
[sweep.axes]
"gains.K1" = [20, 30]
"""


def _inputs(tmp_path: Path) -> None:
    (tmp_path / "exp.toml").write_text(EXPERIMENT)
    (tmp_path / "study.toml").write_text(STUDY)
    (tmp_path / "log.csv").write_text("t,q[joint1],q[joint2],tau[joint1],tau[joint2]\n0,0,0,0,0\n")


#: every command, as the command line that writes to OUT (a folder, or the file OUT/bench.json),
#: one of the files it writes there, and the first line it prints once its work begins
COMMANDS = {
    "run": (["run", "{tmp}/exp.toml", "--out", "{out}"], "summary.json", "two_link_arm (2 joints)"),
    "track": (
        ["track", "--robot", "paper_arm", "--trajectory", "paper1", "--t-final", "0.1", "--out", "{out}"],
        "trajectory.csv",
        "two_link_arm (2 joints)",
    ),
    "paper": (["paper", "--case", "1", "--t-final", "6", "--out", "{out}"], "fig1.png", "case 1"),
    "certify": (["certify", "--robot", "paper_arm", "--out", "{out}"], "certificate.json", "searching"),
    "sweep": (["sweep", "{tmp}/study.toml", "--out", "{out}", "--workers", "1"], "study.json", "2 runs in 2 chunks"),
    "compare": (
        ["compare", "--robot", "paper_arm", "--schemes", "paper", "--scenarios", "sampled", "--out", "{out}"],
        "comparison.csv",
        "cells, on",
    ),
    "bench": (["bench", "--quick", "--out", "{out}/bench.json"], "bench.json", "controller cost"),
    "drive": (
        ["drive", str(ROOT / "examples" / "drive_fr3.toml"), "--franka", "127.0.0.77", "--out", "{out}"],
        "drive.csv",
        "franky",
    ),
    "excite": (
        ["excite", "--robot", "paper_arm", "--duration", "20", "--out", "{out}"],
        "excitation.json",
        "excitation:",
    ),
    "identify": (
        ["identify", "{tmp}/log.csv", "--robot", "paper_arm", "--method", "wls", "--out", "{out}"],
        "identified.urdf",
        "standard parameters",
    ),
}


def _argv(command: str, tmp_path: Path, out: Path | str, force: bool = False) -> list[str]:
    argv = [a.format(tmp=tmp_path, out=out) for a in COMMANDS[command][0]]
    return [*argv, "--force"] if force else argv


def _refused(argv: list[str], capsys, started: str) -> str:
    """The command's stderr; it exited 2 without starting its work."""
    code = main(argv)
    captured = capsys.readouterr()
    assert code == 2, captured.err
    assert started not in captured.err + captured.out, captured.err  # refused before any work
    return captured.err


@pytest.fixture
def read_only(tmp_path: Path):
    """A folder that takes no new file: mode 0o555, or for root (whom permission bits do not
    stop) a read-only mount when the machine allows one, else a folder of /proc."""
    folder = tmp_path / "ro"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        (folder / "probe").touch()
    except OSError:
        yield folder
        folder.chmod(0o755)
        return
    (folder / "probe").unlink()
    folder.chmod(0o755)
    yield Path("/proc/self/fdinfo")


# ---------------------------------------------------------------------- class 10: unusable --out
BAD_OUT = {
    "under /proc": (lambda tmp: "/proc/armtrack-out", r"is in /proc, a file system of the kernel"),
    "below a file": (lambda tmp: str(tmp / "a_file" / "out"), r"a_file is a file, not a folder"),
    "read-only": (None, r"(does not accept new files|a file system of the kernel)"),
    "a 300-character name": (lambda tmp: str(tmp / ("x" * 300)), r"the name 'x{24}'… is 300 bytes long; the file"),
}


@pytest.mark.parametrize("command", list(COMMANDS))
@pytest.mark.parametrize("case", list(BAD_OUT))
def test_an_unusable_out_is_refused_before_work_by_every_command(snapshot, tmp_path, capsys, read_only, command, case):
    _inputs(tmp_path)
    (tmp_path / "a_file").write_text("mine")
    make, message = BAD_OUT[case]
    out = str(read_only / "out") if make is None else make(tmp_path)
    before = snapshot(tmp_path)
    err = _refused(_argv(command, tmp_path, out), capsys, COMMANDS[command][2])
    assert f"armtrack {command}: error: " in err and re.search(message, err), err
    assert snapshot(tmp_path) == before  # nothing created or changed anywhere


# ---------------------------------------------------------------------- class 4: links
@pytest.mark.parametrize("command", list(COMMANDS))
@pytest.mark.parametrize("target", ["dangling", "a file of the user's"])
def test_a_link_at_an_output_file_is_never_written_through_even_with_force(snapshot, tmp_path, capsys, command, target):
    _inputs(tmp_path)
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    name = COMMANDS[command][1]
    if target != "dangling":
        (elsewhere / "precious").write_text("the user's own")
    (out / name).symlink_to(elsewhere / "precious")
    before = snapshot(tmp_path)
    err = _refused(_argv(command, tmp_path, out, force=True), capsys, COMMANDS[command][2])
    assert f"{out / name} -> {elsewhere / 'precious'}: is a symbolic link; armtrack does not write through" in err
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("command", list(COMMANDS))
def test_an_out_folder_that_is_a_link_is_refused_even_with_force(snapshot, tmp_path, capsys, command):
    _inputs(tmp_path)
    real = tmp_path / "real"
    real.mkdir()
    (real / "keep.txt").write_text("mine")
    (tmp_path / "out").symlink_to(real)
    before = snapshot(tmp_path)
    err = _refused(_argv(command, tmp_path, tmp_path / "out", force=True), capsys, COMMANDS[command][2])
    assert "it is a symbolic link" in err and "armtrack does not write through links" in err
    assert snapshot(tmp_path) == before


def test_sweep_force_never_deletes_through_a_linked_parts_folder(snapshot, tmp_path, capsys):
    """``--force`` with ``OUT/parts`` linked elsewhere used to delete a file there (class 4)."""
    _inputs(tmp_path)
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "chunk-000000.parquet").write_text("not armtrack's")
    assert main(_argv("sweep", tmp_path, out)) == 0
    capsys.readouterr()
    shutil.rmtree(out / "parts")
    (out / "parts").symlink_to(elsewhere)
    before = snapshot(tmp_path)
    err = _refused(_argv("sweep", tmp_path, out, force=True), capsys, "2 runs in 2 chunks")
    assert f"{out / 'parts'} -> {elsewhere}: is a symbolic link" in err
    assert snapshot(tmp_path) == before


def test_the_lock_and_temporary_names_are_never_followed(tmp_path):
    """A link planted at the lock's name, or at a temporary file's (created exclusively, with
    O_NOFOLLOW, inside the folder), is refused or not followed: nothing is written elsewhere."""
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    out.mkdir()
    elsewhere.mkdir()
    (out / LOCK).symlink_to(elsewhere / "lock")
    with pytest.raises(OverwriteError, match=r"\.armtrack\.lock -> .*elsewhere/lock: is a symbolic link"):
        outputs.output_folder(out, files=["a.txt"])
    (out / LOCK).unlink()
    with outputs.output_folder(out, files=["a.txt"]) as folder:
        for name in [n for n in os.listdir(out) if n.endswith(TMP_SUFFIX)]:
            (out / name).unlink()
        with folder.file("a.txt") as fh:
            tmp = next(n for n in os.listdir(out) if n.endswith(TMP_SUFFIX))
            fh.write(b"whole")
        assert tmp.startswith(".a.txt.") and (out / "a.txt").read_bytes() == b"whole"
    assert sorted(os.listdir(out)) == ["a.txt"] and os.listdir(elsewhere) == []


# ---------------------------------------------------------------------- class 5: a folder in use
@pytest.mark.parametrize("command", list(COMMANDS))
def test_a_folder_in_use_is_refused_naming_the_command_that_holds_it(snapshot, tmp_path, capsys, command):
    _inputs(tmp_path)
    out = tmp_path / "out"
    with OutputFolder.open(out):  # another armtrack command holds it
        before = snapshot(tmp_path)
        err = _refused(_argv(command, tmp_path, out), capsys, COMMANDS[command][2]) if command != "bench" else None
        if command == "bench":  # a single file: its own lock, taken here by "another bench"
            with OutputFolder.open(out, lock=".bench.json.armtrack-lock"):
                err = _refused(_argv(command, tmp_path, out), capsys, COMMANDS[command][2])
        assert f"{out} is in use by pid {os.getpid()}" in err and "two armtrack commands never write to one" in err
        assert snapshot(tmp_path) == before


@pytest.mark.slow
def test_two_sweeps_into_one_out_cannot_mix_their_results(tmp_path):
    """Class 5: the second sweep is refused while the first runs (it used to exit 0 and mix
    the two studies in one results.parquet)."""
    _inputs(tmp_path)
    long_study = STUDY.replace("[20, 30]", "[20, 30, 40, 50]").replace('base = "exp.toml"', 'base = "long.toml"')
    (tmp_path / "long.toml").write_text(EXPERIMENT.replace("t_final = 0.2", "t_final = 30.0"))
    (tmp_path / "a.toml").write_text(long_study)
    cmd = [sys.executable, "-m", "armtrack", "sweep", "--workers", "1", "--no-progress", "--out", str(tmp_path / "out")]
    first = subprocess.Popen([*cmd, str(tmp_path / "a.toml")], env=ENV, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not (tmp_path / "out" / "study.json").exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    second = subprocess.run([*cmd, str(tmp_path / "study.toml"), "--force"], env=ENV, capture_output=True, text=True)
    first.send_signal(signal.SIGINT)
    first.wait(timeout=120)
    assert second.returncode == 2, second.stderr
    assert f"is in use by pid {first.pid} (armtrack sweep" in second.stderr


# ---------------------------------------------------------------------- class 11: kill -9 mid-write
KILL_MID_WRITE = textwrap.dedent(
    """
    import os, signal, sys
    from armtrack.cli import main
    from armtrack.simulation.result import SimulationResult
    write = SimulationResult.write_csv
    def half_then_killed(self, fh):  # the kill -9 lands halfway through trajectory.csv
        write(self, fh)
        fh.flush()
        os.ftruncate(fh.fileno(), fh.tell() // 2)
        os.kill(os.getpid(), signal.SIGKILL)
    SimulationResult.write_csv = half_then_killed
    main(sys.argv[1:])
    """
)


def test_kill_9_while_run_writes_leaves_no_truncated_file_and_the_rerun_works(tmp_path):
    _inputs(tmp_path)
    out = tmp_path / "out"
    script = tmp_path / "kill.py"
    script.write_text(KILL_MID_WRITE)
    killed = subprocess.run([sys.executable, str(script), "run", str(tmp_path / "exp.toml"), "--out", str(out)],
                            env=ENV, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    assert [n for n in os.listdir(out) if not n.startswith(".")] == []  # no file under a final name
    rerun = subprocess.run([sys.executable, "-m", "armtrack", "run", str(tmp_path / "exp.toml"), "--out", str(out)],
                           env=ENV, capture_output=True, text=True, timeout=300)  # fmt: skip
    assert rerun.returncode == 0, rerun.stderr  # no --force needed
    assert sorted(os.listdir(out)) == sorted(output_files())  # the leftovers removed
    lines = (out / "trajectory.csv").read_text().splitlines()
    assert len(lines) == 1 + 21 and lines[-1].startswith("0.2,")  # whole: 0 … 0.2 s every 0.01 s


# ---------------------------------------------------------------------- class 10: a full disk
FULL_DISK = textwrap.dedent(
    """
    import os, subprocess, sys
    mnt, size, argv = sys.argv[1], sys.argv[2], sys.argv[3:]
    subprocess.run(["mount", "-t", "tmpfs", "-o", "size=" + size, "tmpfs", mnt], check=True)
    proc = subprocess.run([sys.executable, "-m", "armtrack", *argv], capture_output=True, text=True)
    print(proc.returncode)
    print(sorted(os.listdir(mnt + "/out")) if os.path.isdir(mnt + "/out") else "no folder")
    print(proc.stderr)
    """
)


def _namespaces_work() -> bool:
    if shutil.which("unshare") is None or shutil.which("mount") is None:
        return False
    return subprocess.run(["unshare", "-Urm", "true"], capture_output=True).returncode == 0


@pytest.mark.skipif(not _namespaces_work(), reason="needs unprivileged user and mount namespaces for a small tmpfs")
@pytest.mark.parametrize(("command", "size"), [("run", "96k"), ("sweep", "8k")])
def test_a_full_disk_gives_an_armtrack_error_and_leaves_no_partial_file(tmp_path, command, size):
    """A tmpfs of 96 kB (the run's files, a trajectory of 10 s and figures, do not fit) or 8 kB
    (the sweep's lock fits, its study.json does not). Exit 5 with the file named and 'No space
    left on device'; no temporary file, no 0-byte results.parquet.tmp, no partial file left."""
    _inputs(tmp_path)
    (tmp_path / "exp.toml").write_text(EXPERIMENT.replace("t_final = 0.2", "t_final = 10.0"))
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    script = tmp_path / "full.py"
    script.write_text(FULL_DISK)
    argv = _argv(command, tmp_path, mnt / "out")
    proc = subprocess.run(["unshare", "-Urm", sys.executable, str(script), str(mnt), size, *argv], env=ENV,
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    code, listing, err = proc.stdout.split("\n", 2)
    assert code == "5", proc.stdout + proc.stderr
    assert "(No space left on device, ENOSPC); nothing was left half-written" in err, err
    assert "Traceback" not in err
    kept = eval(listing) if listing != "no folder" else []
    assert not [n for n in kept if n.endswith(TMP_SUFFIX) or n.endswith(".tmp")], kept
    assert kept in ([], ["parts"]) if command == "sweep" else not (set(kept) & {"trajectory.csv", "summary.json"})


def test_library_writers_turn_a_write_error_into_an_armtrack_error(tmp_path, monkeypatch):
    """A failing write (here: EFBIG from a file size limit, in a child) raises OutputError
    naming the file; the file of that name keeps its old bytes and no temporary file is left."""
    script = textwrap.dedent(
        """
        import resource, signal, sys
        from pathlib import Path
        from armtrack.io.outputs import atomic_file
        from armtrack.errors import OutputError
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (1000, 1000))
        path = Path(sys.argv[1])
        try:
            with atomic_file(path, overwrite=True) as fh:
                fh.write(bytes(5000))
        except OutputError as exc:
            print(exc)
        """
    )
    path = tmp_path / "result.bin"
    path.write_bytes(b"old")
    proc = subprocess.run([sys.executable, "-c", script, str(path)], env=ENV, capture_output=True, text=True)
    assert f"cannot write {path} (File too large, EFBIG); nothing was left half-written" in proc.stdout, proc.stderr
    assert path.read_bytes() == b"old" and sorted(os.listdir(tmp_path)) == ["result.bin"]


# ---------------------------------------------------------------------- class 12: bench
def test_bench_refuses_proc_and_a_linked_file_before_measuring(snapshot, tmp_path, capsys):
    elsewhere = tmp_path / "elsewhere.json"
    elsewhere.write_text("{}")
    (tmp_path / "bench.json").symlink_to(elsewhere)
    before = snapshot(tmp_path)
    for out, message in (("/proc/armtrack/bench.json", "is in /proc"), (str(tmp_path / "bench.json"), "-> ")):
        err = _refused(["bench", "--quick", "--force", "--out", out], capsys, "controller cost")
        assert message in err
    assert snapshot(tmp_path) == before


# ---------------------------------------------------------------------- the policy's own checks
def test_a_refused_run_leaves_no_folder_and_its_lock_is_gone_after_a_run(tmp_path):
    out = tmp_path / "new" / "out"
    with pytest.raises(ConfigError), outputs.output_folder(out, files=["a"]):
        raise ConfigError("refused while the folder is held")
    assert not (tmp_path / "new").exists()  # the folders it created, empty, are removed
    with outputs.output_folder(out, files=["a"]) as folder:
        assert (out / LOCK).read_text().startswith(f"pid {os.getpid()} (")
        folder.write_text("a", "x")
    assert sorted(os.listdir(out)) == ["a"]


def test_a_transaction_places_every_file_or_none(tmp_path):
    out = tmp_path / "out"
    with outputs.output_folder(out, files=["a", "b"]) as folder:
        with pytest.raises(KeyboardInterrupt), folder.transaction():
            folder.write_text("a", "1")
            raise KeyboardInterrupt
        assert folder.names() == []
        with folder.transaction():
            folder.write_text("a", "1")
            folder.write_text("b", "2")
            assert folder.names() == []  # not yet: they take their names together
        assert folder.names() == ["a", "b"]


def test_an_output_error_is_an_oserror_and_an_armtrack_error():
    assert issubclass(OutputError, OSError) and issubclass(FolderInUseError, BlockingIOError)
