"""Every TOML file armtrack reads goes through one reader (armtrack.io.toml.read_toml): hostile
files give armtrack's own error, naming the file and the fix, before anything runs, for each
command that reads one (run, sweep, compare, drive) and for the library loaders."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from armtrack.cli import main
from armtrack.compare.config import load_comparison as load_compare
from armtrack.errors import ConfigError
from armtrack.experiment import load_experiment
from armtrack.io.toml import MAX_TOML_DEPTH, nesting_depth, read_toml, tomllib
from armtrack.study import load_study

DEEP = 100_000
HOSTILE = {
    "not UTF-8": (b'description = "\xff\xfe"\n', r"not a text file in UTF-8 \(byte 15 cannot be decoded\), on line 1"),
    "nested arrays": (b"x = " + b"[" * DEEP + b"]" * DEEP, rf"more than {MAX_TOML_DEPTH} levels deep \(line 1\)"),
    "nested inline tables": (b"x = " + b"{a=" * DEEP + b"1" + b"}" * DEEP, "nested more than 32 levels deep"),
    "a dotted key": (b"a" + b".a" * DEEP + b" = 1\n", "tables, arrays or dotted keys nested more than 32 levels"),
    "a table header": (b"\n\n[a" + b".a" * DEEP + b"]\nx = 1\n", r"nested more than 32 levels deep \(line 3\)"),
    "too large": (None, r"is 2\.0 MiB; the limit is 1 MiB"),
}  # fmt: skip


def _hostile(tmp_path: Path, case: str) -> Path:
    path = tmp_path / "hostile.toml"
    content = HOSTILE[case][0]
    if content is None:
        with path.open("wb") as fh:
            fh.truncate(2 * 2**20)
    else:
        path.write_bytes(content)
    return path


COMMANDS = {
    "run": lambda p: ["run", str(p)],
    "sweep": lambda p: ["sweep", str(p), "--out", str(p.parent / "out")],
    "compare": lambda p: ["compare", str(p), "--out", str(p.parent / "out")],
    "drive": lambda p: ["drive", str(p), "--franka", "127.0.0.77", "--out", str(p.parent / "out")],
}


@pytest.mark.parametrize("case", list(HOSTILE))
@pytest.mark.parametrize("command", list(COMMANDS))
def test_every_command_refuses_a_hostile_toml_file_before_work(tmp_path, capsys, monkeypatch, command, case):
    """Non-UTF-8 bytes, nesting 100 000 deep (arrays, inline tables, dotted keys, headers: a
    RecursionError or an exhausted machine in tomllib) and a 2 MiB file: exit 2 with the file and
    the fix, and nothing created (the drive connects to nothing: 127.0.0.77 does not answer)."""
    monkeypatch.chdir(tmp_path)
    path = _hostile(tmp_path, case)
    assert main(COMMANDS[command](path)) == 2
    err = capsys.readouterr().err
    assert "hostile.toml" in err and f"armtrack {command}: error:" in err
    assert re.search(HOSTILE[case][1], err), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hostile.toml"]


@pytest.mark.parametrize("loader", [load_experiment, load_study, load_compare, lambda p: read_toml(p, "scenario file")])
def test_library_loaders_share_the_reader(tmp_path, loader):
    path = _hostile(tmp_path, "a dotted key")
    with pytest.raises(ConfigError, match=r"hostile\.toml: tables, arrays or dotted keys nested more than 32 levels"):
        loader(path)


@pytest.mark.parametrize(
    ("text", "depth"),
    [
        ('a = 1\n[b]\nc = "x.y.z"\n', 2),  # dots in strings are no key parts
        ("t = 1.5\nu = [1.5, 2.5]\n", 2),  # nor in numbers
        ("[scenarios.mine]\nbits = 12\n", 3),
        ("x = [[1, 2], [3, {a.b.c = 4}]]\n", 6),
        ("x = '''\n[[[[[[\n'''\ny = 1 # [[[[[[\n", 1),  # brackets in strings and comments
        ('a."b.c".d = 1\n', 3),
    ],
)
def test_nesting_depth_counts_levels_as_tomllib_builds_them(text, depth):
    """The depth of the text, checked against the depth of what tomllib builds from it (an
    independent count: levels of nested dicts and lists, plus one for the value)."""
    assert nesting_depth(text)[0] == depth

    def levels(x) -> int:
        if isinstance(x, dict):
            return 1 + max((levels(v) for v in x.values()), default=0)
        if isinstance(x, list):
            return 1 + max((levels(v) for v in x), default=0)
        return 0

    assert levels(tomllib.loads(text)) <= depth


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("scenarios = 5\n", r"\[scenarios\] must be a table, got int 5; write it as a \[scenarios\] section of "),
        ('output = "out"\n', r"\[output\] must be a table, got str 'out'; write it as a \[output\] section"),
        ("compare = [1, 2]\n", r"\[compare\] must be a table, got list \[1, 2\]"),
    ],
)
def test_compare_file_tables_given_as_plain_values(tmp_path, capsys, text, match):
    path = tmp_path / "cmp.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_compare(path)
    assert main(["compare", str(path), "--out", str(tmp_path / "out")]) == 2
    assert "cmp.toml: [" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
