"""``armtrack sweep`` under hostile input (issue 22, classes 4, 5, 8 and 10): resume accepts only
parts of the same study and schema, a changed or damaged output folder is refused with the file
named and the fix, ``record_dt`` and the study's size are checked before any run, and the
study files themselves go through the one TOML reader.

Every refusal is checked for its error and message, for coming before any run (no part, no
results, and for a fresh folder no study.json written), and for leaving every other file as it
was (:func:`snapshot`).
"""

from __future__ import annotations

import json
import os
import re
import shutil
import tracemalloc
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from armtrack.cli import main
from armtrack.errors import ConfigError, OverwriteError
from armtrack.study import load_study, read_results, run_study
from armtrack.study.axes import MAX_RUNS

EXPERIMENT = """\
[robot]
example = "paper_arm"
[trajectory]
family = "paper2"
[simulation]
mode = "sampled"
rate = 500
t_final = 0.2
settle_time = 0.1
"""
STUDY = """\
base = "exp.toml"
[sweep]
chunk = 1
{sweep}
[sweep.axes]
{axes}
"""
AXES = '"gains.K1" = [20, 30, 40]'
QUIET = {"progress": False, "log": lambda _: None, "workers": 1}


def _study(tmp_path: Path, sweep: str = "", axes: str = AXES, name: str = "study.toml") -> Path:
    (tmp_path / "exp.toml").write_text(EXPERIMENT)
    path = tmp_path / name
    path.write_text(STUDY.format(sweep=sweep, axes=axes))
    return path


@pytest.fixture
def stored(tmp_path: Path) -> Path:
    """A finished study of three runs in ``tmp_path/out``."""
    run_study(load_study(_study(tmp_path)), tmp_path / "out", **QUIET)
    return tmp_path / "out"


def _resume(tmp_path: Path, capsys, *extra: str) -> str:
    code = main(["sweep", str(tmp_path / "study.toml"), "--out", str(tmp_path / "out"), "--workers", "1",
                 "--no-progress", *extra])  # fmt: skip
    err = capsys.readouterr().err
    assert code == 2, err
    assert "runs in" not in err.split("error:")[0]  # refused before the study's estimate, before any run
    return err


# ---------------------------------------------------------------------- class 5: resume, same study only
def _foreign_part(tmp_path: Path) -> Path:
    """A part of another study (another K1 grid) in a folder of its own."""
    other = tmp_path / "other"
    other.mkdir()
    run_study(load_study(_study(other, axes='"gains.K1" = [50, 60, 70]')), other / "out", **QUIET)
    return other / "out" / "parts" / "chunk-000001.parquet"


def _part_of_another_schema(path: Path) -> None:
    """The part's rows with run ids as floats (NaN) and no fingerprint, as an older sweep wrote."""
    table = pq.read_table(path).to_pandas()
    table["run_id"] = float("nan")
    pq.write_table(pa.Table.from_pandas(table, preserve_index=False).replace_schema_metadata({}), path)


TAMPER = {
    "a part of another study": (
        lambda out, tmp: shutil.copyfile(_foreign_part(tmp), out / "parts" / "chunk-000001.parquet"),
        r"chunk-000001\.parquet belongs to another study \(hash [0-9a-f]{12}…, this one [0-9a-f]{12}…\); armtrack "
        r"never merges two studies",
    ),
    "a part of another schema (NaN run ids)": (
        lambda out, tmp: _part_of_another_schema(out / "parts" / "chunk-000002.parquet"),
        r"chunk-000002\.parquet has no fingerprint, this armtrack writes schema 2",
    ),
    "a part named chunk-abc.parquet": (
        lambda out, tmp: (out / "parts" / "chunk-abc.parquet").write_bytes(b"x"),
        r"chunk-abc\.parquet is not a part armtrack wrote \(parts are chunk-NNNNNN\.parquet\)",
    ),
    "a part of a chunk the study has not": (
        lambda out, tmp: shutil.copyfile(
            out / "parts" / "chunk-000000.parquet", out / "parts" / "chunk-000007.parquet"
        ),
        r"chunk-000007\.parquet: this study has chunks 0 to 2, not 7",
    ),
    "a part renamed to another chunk's name": (
        lambda out, tmp: os.replace(out / "parts" / "chunk-000000.parquet", out / "parts" / "chunk-000001.parquet"),
        r"chunk-000001\.parquet holds runs \[0\] of chunk\(s\) \[0\], its name says chunk 1 with runs \[1\]",
    ),
    "a truncated part": (
        lambda out, tmp: os.truncate(out / "parts" / "chunk-000001.parquet", 100),
        r"chunk-000001\.parquet cannot be read as Parquet \(.*\); it is corrupt or truncated",
    ),
    "a corrupt part": (
        lambda out, tmp: (out / "parts" / "chunk-000001.parquet").write_bytes(b"PAR1" + bytes(64) + b"PAR1"),
        r"chunk-000001\.parquet cannot be read as Parquet",
    ),
    "a part that is a link": (
        lambda out, tmp: (
            (out / "parts" / "chunk-000001.parquet").unlink()
            or (out / "parts" / "chunk-000001.parquet").symlink_to(tmp / "exp.toml")
        ),
        r"chunk-000001\.parquet is a symbolic link, not a part armtrack wrote",
    ),
    "parts/ a file": (
        lambda out, tmp: shutil.rmtree(out / "parts") or (out / "parts").write_text("x"),
        r"parts is a file, but armtrack keeps a folder there",
    ),
    "a tampered study.json (its study edited)": (
        lambda out, tmp: _edit_json(out / "study.json", lambda m: m["study"]["sweep"].update(seed=99)),
        r"study\.json was edited: its study does not match its own hash",
    ),
    "a study.json of another format": (
        lambda out, tmp: _edit_json(out / "study.json", lambda m: m.update(format=1)),
        r"study\.json has format 1; this armtrack writes format 2",
    ),
    "a truncated study.json": (
        lambda out, tmp: os.truncate(out / "study.json", 50),
        r"study\.json is not valid JSON \(.*\); it was cut or edited",
    ),
    "study.json not a study": (
        lambda out, tmp: (out / "study.json").write_text("[1, 2]"),
        r"study\.json does not describe a study",
    ),
}


def _edit_json(path: Path, change) -> None:
    meta = json.loads(path.read_text())
    change(meta)
    path.write_text(json.dumps(meta))


@pytest.mark.parametrize("case", list(TAMPER))
def test_resume_refuses_whatever_is_not_this_studys(snapshot, tmp_path, capsys, stored, case):
    tamper, message = TAMPER[case]
    tamper(stored, tmp_path)
    before = snapshot(tmp_path)
    err = _resume(tmp_path, capsys, "--resume")
    assert "armtrack sweep: error: " in err and re.search(message, err), err
    assert "pass --force to start the study over" in err or "choose another" in err
    assert snapshot(tmp_path) == before  # nothing merged, nothing removed, nothing written


def test_plotting_refuses_a_foreign_part_too(tmp_path, stored):
    shutil.copyfile(_foreign_part(tmp_path), stored / "parts" / "chunk-000001.parquet")
    with pytest.raises(ConfigError, match=r"belongs to another study"):
        read_results(stored)


@pytest.mark.parametrize("what", ["study.json", "results.parquet"])
def test_force_when_a_result_file_is_a_folder_is_refused(snapshot, tmp_path, capsys, what):
    _study(tmp_path)
    (tmp_path / "out" / what).mkdir(parents=True)
    (tmp_path / "out" / what / "mine.txt").write_text("mine")
    before = snapshot(tmp_path)
    err = _resume(tmp_path, capsys, "--force")
    assert f"cannot write {tmp_path / 'out' / what}: it is a folder; move it away or choose another folder" in err
    assert snapshot(tmp_path) == before


def test_force_removes_only_the_studys_own_files(tmp_path, stored):
    (stored / "notes.txt").write_text("mine")
    (stored / "parts" / "README").write_text("mine too")
    run_study(load_study(_study(tmp_path)), stored, force=True, **QUIET)
    assert (stored / "notes.txt").read_text() == "mine" and (stored / "parts" / "README").exists()


def test_a_session_that_stores_nothing_leaves_nothing_so_the_rerun_needs_no_flag(tmp_path, capsys):
    """A study whose every chunk fails to be stored (here: Ctrl-C as the first chunk is given
    to the executor) leaves no study.json: the rerun needs neither --resume nor --force."""
    path = _study(tmp_path)
    from armtrack.simulation import executors

    def interrupted(self, task, items):
        raise KeyboardInterrupt
        yield  # pragma: no cover

    original = executors.LocalExecutor.map
    executors.LocalExecutor.map = interrupted
    try:
        with pytest.raises(KeyboardInterrupt):
            run_study(load_study(path), tmp_path / "out", **QUIET)
    finally:
        executors.LocalExecutor.map = original
    assert not (tmp_path / "out").exists()
    assert run_study(load_study(path), tmp_path / "out", **QUIET).n_done == 3


# ---------------------------------------------------------------------- class 5: record_dt
@pytest.mark.parametrize(
    ("record_dt", "message"),
    [
        (
            "0.0004",
            r"record_dt = 0\.0004 s is shorter than the sample period 1/1000 Hz = 0\.001 s.*record_dt = 0\.002",
        ),
        ("1e300", r"record_dt = 1e\+300 s is longer than a run \(t_final = 0\.2 s\)"),
        ("inf", r"record_dt must be a positive number of seconds, a finite number; got inf"),
        ("-0.01", r"record_dt must be a positive number of seconds, got -0\.01"),
        ('"fast"', r"record_dt must be a positive number of seconds, got str 'fast'"),
    ],
)
def test_record_dt_no_run_can_be_recorded_at_is_refused_before_any_run(snapshot, tmp_path, capsys, record_dt, message):
    _study(tmp_path, sweep=f"record_dt = {record_dt}", axes='"simulation.rate" = [500, 1000]')
    before = snapshot(tmp_path)
    err = _resume(tmp_path, capsys)
    assert re.search(message, err), err
    assert snapshot(tmp_path) == before and not (tmp_path / "out").exists()


@pytest.mark.parametrize("record_dt", ["0.004", "0.003"])  # 0.003 s: on the nearest sample grid at 500 Hz
def test_a_record_dt_of_every_rates_period_runs(tmp_path, record_dt):
    path = _study(tmp_path, sweep=f"record_dt = {record_dt}", axes='"simulation.rate" = [500, 1000]')
    done = run_study(load_study(path), tmp_path / "out", **QUIET)
    assert done.status_counts == {"ok": 2}


# ---------------------------------------------------------------------- class 8: sizes
SIZES = {
    "a grid of 1e12 runs": (
        '"gains.K1" = { linspace = [1, 2, 10000] }\n"gains.L_d" = { linspace = [1, 2, 10000] }\n'
        '"gains.Lambda1" = { linspace = [1, 2, 10000] }',
        "",
        r"\[sweep\] 1e\+12 runs of about .* kB each .* need .* GiB, more than the 4 GiB a study may hold: at most \d+",
    ),
    "a linspace n of 1e12": (
        '"gains.K1" = { linspace = [1, 2, 1e12] }',
        "",
        rf"linspace n = 1e\+12 values; a study holds at most {MAX_RUNS} runs",
    ),
    "a linspace n of inf": (
        '"gains.K1" = { linspace = [1, 2, inf] }',
        "",
        r"linspace = \[a, b, n\] needs n a whole number ≥ 1, got n = inf",
    ),
    "a logspace n of 1e9": (
        '"gains.K1" = { logspace = [0, 2, 1000000000] }',
        "",
        rf"logspace n = 1e\+09 values; a study holds at most {MAX_RUNS}",
    ),
    "random n of 1e11": (
        '"gains.K1" = { linspace = [1, 2, 3] }',
        'method = "random"\nn = 100000000000',
        r"1e\+11 runs of about .* kB each",
    ),
    "lhs n of 1e11 written as a float": (
        '"gains.K1" = { linspace = [1, 2, 3] }',
        'method = "lhs"\nn = 1e11',
        r"\[sweep\] n must be a whole number ≥ 1, got 100000000000\.0",
    ),
}


@pytest.mark.parametrize("case", list(SIZES))
def test_a_study_that_cannot_fit_is_refused_at_once_without_allocating(tmp_path, case):
    axes, sweep, message = SIZES[case]
    path = _study(tmp_path, sweep=sweep, axes=axes)
    tracemalloc.start()
    try:
        with pytest.raises(ConfigError, match=message):
            load_study(path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 50 * 2**20  # refused from the counts: nothing of the study's size was made


def test_a_huge_base_file_is_refused_before_it_is_read(tmp_path):
    big = tmp_path / "exp.toml"
    with big.open("wb") as fh:
        fh.write(EXPERIMENT.encode())
        fh.truncate(100 * 2**20)  # 100 MB (sparse)
    (tmp_path / "study.toml").write_text(STUDY.format(sweep="", axes=AXES))
    with pytest.raises(ConfigError, match=r"base experiment file .*exp\.toml.* is 100\.0 MiB; the limit is 1 MiB"):
        load_study(tmp_path / "study.toml")


@pytest.mark.parametrize("text", [b'base = "exp.toml"\n[sweep]\n# caf\xe9\n', b"[sweep]\n" + b"a = " + b"[" * 100_000])
def test_hostile_study_files_go_through_the_one_toml_reader(tmp_path, text):
    (tmp_path / "study.toml").write_bytes(text)
    expected = r"study\.toml: (not a text file in UTF-8 \(byte 31|.*nested more than 32 levels)"
    with pytest.raises(ConfigError, match=expected):
        load_study(tmp_path / "study.toml")


def test_the_stored_study_is_not_replaced_without_a_flag(snapshot, tmp_path, capsys, stored):
    before = snapshot(tmp_path)
    err = _resume(tmp_path, capsys)
    assert "already holds a study (study.json, results.parquet, parts); pass --resume" in err
    assert snapshot(tmp_path) == before
    with pytest.raises(OverwriteError):
        run_study(load_study(tmp_path / "study.toml"), stored, **QUIET)
