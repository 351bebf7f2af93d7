"""Every fenced shell block and Python snippet of the README and of the documentation pages runs,
in page order (issue 13, §4; issue 23, item 7), each block twice in a row (a newcomer runs its
commands again: nothing a first run wrote may stop the second). A page's block that drives
franky-sim runs once: each drive follows the simulated arm's clock (docs/drive.md's block takes
about three minutes on a busy 2-core machine), and it writes through the same output folder,
with ``--force``, as every command run twice here.

The README's blocks run as the user runs them, each command in a process of its own. The pages'
``armtrack`` commands run in this process through :func:`armtrack.cli.main` (the same parser and
exit codes as the console script, without a Python start-up per command); their Python snippets
in a process of their own. A page's block whose every command another test already runs
identically is listed in :data:`RUN_ELSEWHERE`, with where.

A page's blocks are the fenced code blocks whose language is ``bash``/``sh``/``shell``
(each command line of it, continuation lines joined, comments dropped) or ``python``. They run
in a scratch folder holding a copy of ``examples/``, as a user who cloned the repository runs
them from its root; a page's blocks share that folder, so a block may read what an earlier
block of the same page wrote.

A block that must not run here says so, and why, on the line just before its opening fence,
with the one marker ``<!-- not run: REASON -->`` (an HTML comment: invisible on GitHub and in
the documentation site): a real robot, a cluster, a measurement that takes minutes, a build of
the virtualenv. Every other block runs; an ``armtrack`` command outside a fenced block, or a
shell block with a command that is not ``armtrack`` and carries no marker, fails the test.
"""

from __future__ import annotations

import contextlib
import io
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from armtrack.cli import main

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = ROOT / "docs"
SHELL = ("bash", "sh", "shell")
NOT_RUN = re.compile(r"^<!--\s*not run:\s*(?P<reason>.+?)\s*-->$")
FENCE = re.compile(r"^```(?P<lang>[\w{}-]*)")


@dataclass(frozen=True)
class Block:
    """One fenced block of a page: its language, its first line's number, its text, and the
    reason it is not run (None: it runs)."""

    page: str
    line: int
    lang: str
    code: str
    not_run: str | None

    def commands(self) -> list[str]:
        """The command lines of a shell block (continuations joined, comments dropped)."""
        out, pending = [], ""
        for raw in self.code.splitlines():
            line = raw.strip()
            if not line or (line.startswith("#") and not pending):
                continue
            line = pending + line
            if line.endswith("\\"):
                pending = line[:-1].rstrip() + " "
                continue
            pending = ""
            out.append(re.sub(r"\s+#.*$", "", line))
        return out


def pages() -> list[Path]:
    """The README, then the documentation's Markdown pages in the order of its table of contents."""
    index = (DOCS / "index.md").read_text(encoding="utf-8")
    names = re.findall(r"^([a-z][\w/-]*)$", index, flags=re.MULTILINE)
    found = [DOCS / f"{n}.md" for n in names if (DOCS / f"{n}.md").is_file()]
    return [README, *found]


def blocks(path: Path) -> list[Block]:
    """The fenced blocks of ``path`` in page order."""
    lines = path.read_text(encoding="utf-8").splitlines()
    out, i = [], 0
    while i < len(lines):
        match = FENCE.match(lines[i])
        if match is None:
            i += 1
            continue
        end = next(k for k in range(i + 1, len(lines)) if lines[k].startswith("```"))
        before = next((lines[k].strip() for k in range(i - 1, -1, -1) if lines[k].strip()), "")
        marker = NOT_RUN.match(before)
        name = path.relative_to(ROOT).as_posix()
        code = "\n".join(lines[i + 1 : end])
        out.append(Block(name, i + 1, match["lang"], code, marker["reason"] if marker else None))
        i = end + 1
    return out


def runnable(path: Path) -> list[Block]:
    return [b for b in blocks(path) if b.lang in (*SHELL, "python") and b.not_run is None]


PAGES = pages()


def test_the_pages_hold_commands_and_snippets() -> None:
    every = [b for p in PAGES for b in runnable(p)]
    assert sum(b.lang == "python" for b in every) >= 2
    commands = [c for b in every if b.lang in SHELL for c in b.commands()]
    assert len(commands) >= 15
    for name in ("paper", "track", "run", "robots", "certify", "compare", "sweep", "drive", "excite", "identify"):
        assert any(c.startswith(f"armtrack {name}") for c in commands), name


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_command_is_in_a_fenced_block_that_runs_or_says_why_not(page: Path) -> None:
    inside = set()
    for b in blocks(page):
        inside.update(range(b.line, b.line + b.code.count("\n") + 2))
        if b.lang in SHELL and b.not_run is None:
            others = [c for c in b.commands() if not c.startswith("armtrack ")]
            assert not others, f"{b.page}:{b.line}: {others} cannot run here; mark the block <!-- not run: why -->"
    text = page.read_text(encoding="utf-8").splitlines()
    loose = [k + 1 for k, line in enumerate(text) if line.startswith("    armtrack ") and k + 1 not in inside]
    assert not loose, f"{page.name}: armtrack commands outside a fenced block at lines {loose}"


def test_the_readme_is_a_newcomers_page() -> None:
    text = README.read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 250
    for page in PAGES[1:]:  # every page of the user guide is linked from it
        if page.stem not in ("architecture", "changelog", "derivations"):
            assert f"docs/{page.name}" in text, page.name


#: (page, first line of a block) → the test that already runs its commands identically (the same
#: options; the output folder aside): the page's test does not run that block again
RUN_ELSEWHERE = {
    ("docs/getting-started.md", "armtrack paper"): "docs/paper.md's block, which also checks the table it prints",
}


def _run_subprocess(block: Block, cwd: Path) -> list[str]:
    """Run the block once, each command (or the snippet) in a process of its own; return the
    stdout of each."""
    outputs = []
    steps = block.commands() if block.lang in SHELL else [block.code]
    for step in steps:
        if block.lang in SHELL:
            cmd = [sys.executable, "-m", "armtrack", "-q", *shlex.split(step)[1:]]
        else:
            cmd = [sys.executable, "-c", step]
        proc = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=900)
        assert proc.returncode == 0, f"{block.page}:{block.line} {step}\n{proc.stderr[-3000:]}"
        outputs.append(proc.stdout)
    return outputs


def _run_in_process(block: Block) -> list[str]:
    """Run a shell block once in this process (in the current folder) through
    :func:`armtrack.cli.main`; return the stdout of each command."""
    outputs = []
    for step in block.commands():
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(["-q", *shlex.split(step)[1:]])
            except SystemExit as exc:  # --version and --help exit through argparse
                code = exc.code
        assert code in (0, None), f"{block.page}:{block.line} {step} exited {code}\n{err.getvalue()[-3000:]}"
        outputs.append(out.getvalue())
    return outputs


def test_the_blocks_run_elsewhere_are_run_there() -> None:
    by_page = {p.relative_to(ROOT).as_posix(): runnable(p) for p in PAGES}
    for (page, code), where in RUN_ELSEWHERE.items():
        assert any(b.code.strip() == code for b in by_page[page]), (page, code)
        other = where.split("'")[0]
        assert any(b.code.strip() == code for b in by_page[other]), (other, code)


@pytest.mark.slow
def test_every_block_of_the_readme_runs_twice_in_order(tmp_path: Path) -> None:
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    todo = runnable(README)
    assert todo, "the README has no block to run"
    for block in todo:
        _run_subprocess(block, tmp_path)
        _run_subprocess(block, tmp_path)
    _nothing_written_outside_armtrack_out(README, tmp_path)


def _drives(block: Block) -> bool:
    """Whether the block drives franky-sim (in real time)."""
    return block.lang in SHELL and any("--franka-sim" in c for c in block.commands())


def _realtime(page: Path):
    """A page whose blocks drive franky-sim runs in the group of the other drives (one at a time)."""
    drives = any(_drives(b) for b in runnable(page))
    marks = [pytest.mark.xdist_group("realtime")] if drives else []
    return pytest.param(page, marks=marks, id=page.name)


@pytest.mark.slow
@pytest.mark.parametrize("page", [_realtime(p) for p in PAGES[1:]])
def test_every_block_of_the_page_runs_twice_in_order(page: Path, tmp_path: Path, monkeypatch) -> None:
    shutil.copytree(ROOT / "examples", tmp_path / "examples")
    name = page.relative_to(ROOT).as_posix()
    todo = [b for b in runnable(page) if (name, b.code.strip()) not in RUN_ELSEWHERE]
    if not todo:
        pytest.skip(f"{page.name} has no block to run")
    monkeypatch.chdir(tmp_path)
    for block in todo:
        for _ in range(1 if _drives(block) else 2):
            first = _run_in_process(block) if block.lang in SHELL else _run_subprocess(block, tmp_path)
        if page == DOCS / "paper.md" and block.code.strip() == "armtrack paper":
            check_paper_table(page, first[0])
    if page == DOCS / "compare.md":
        check_compare_cells(page, tmp_path / "armtrack-out" / "compare-small" / "comparison.md")
    _nothing_written_outside_armtrack_out(page, tmp_path)


def _nothing_written_outside_armtrack_out(page: Path, folder: Path) -> None:
    """Nothing is written into the clone's own folders: outputs go under armtrack-out/."""
    written = {p.name for p in folder.iterdir()} - {"examples", "armtrack-out"}
    assert not written, f"{page.name}'s blocks wrote {sorted(written)} outside armtrack-out/"


def table_rows(text: str) -> dict[str, list[str]]:
    """Rows of the printed results table of ``armtrack paper``: case → its numbers but the wall time."""
    rows = {}
    for line in text.splitlines():
        cells = line.split()
        if len(cells) == 8 and cells[0] in ("1", "2"):
            rows[cells[0]] = cells[1:7]
    return rows


def check_paper_table(page: Path, printed: str) -> None:
    """The table the page shows is what ``armtrack paper`` prints today (all but the wall time)."""
    shown = table_rows(page.read_text(encoding="utf-8"))
    assert shown and shown == table_rows(printed), (shown, printed)


def _tuned_paper_arm_cells(text: str) -> dict[tuple[str, str], str]:
    """(scheme, scenario) → cell of the paper arm's tuned table in a page or in comparison.md."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(("Paper arm (Case 2):", "## paper_arm, tuned")))
    head = next(i for i in range(start, len(lines)) if lines[i].startswith("| scheme |"))
    scenarios = [c.strip() for c in lines[head].strip("|").split("|")][1:]
    cells = {}
    for line in lines[head + 2 :]:
        if not line.startswith("|"):
            break
        row = [c.strip().strip("*") for c in line.strip("|").split("|")]
        cells.update({(row[0], scen): value for scen, value in zip(scenarios, row[1:], strict=True)})
    return cells


def check_compare_cells(page: Path, written: Path) -> None:
    """The page's full table (from the default set, minutes) agrees with the small comparison its
    block ran, in every cell they share (a scheme is tuned per scenario, alone)."""
    shown = _tuned_paper_arm_cells(page.read_text(encoding="utf-8"))
    small = _tuned_paper_arm_cells(written.read_text(encoding="utf-8"))
    assert small and all(shown[key] == value for key, value in small.items()), (small, shown)
