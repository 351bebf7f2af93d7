"""The sizes the project keeps to, read from the source of every module of ``src/armtrack/``:
no module over 400 lines, no function over 60 lines, no function of cyclomatic complexity over
15. Lengths are read with ``ast`` (a function runs from its ``def`` line to its last line,
docstring included, decorators not); complexity is McCabe's, counted by ruff's ``C901`` with the
``max-complexity`` of ``[tool.ruff.lint.mccabe]`` in pyproject.toml. The import graph (no cycle,
no upward import) is held by ``tests/test_structure.py``.

Every module is checked, ``compare/`` and ``parts/`` included. Run as a script
(``python tests/test_code_shape.py``) it prints every module and function over the limits.
"""

from __future__ import annotations

import ast
import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "src" / "armtrack"
MAX_MODULE_LINES = 400
MAX_FUNCTION_LINES = 60
MAX_COMPLEXITY = 15


def _sources(package: Path = PACKAGE) -> list[Path]:
    return sorted(package.rglob("*.py"))


def _name(path: Path) -> str:
    return _shown(path)


def long_modules(package: Path = PACKAGE, limit: int = MAX_MODULE_LINES) -> dict[str, int]:
    """Module path → its number of lines, for every module over ``limit`` lines."""
    out = {}
    for path in _sources(package):
        n = len(path.read_text(encoding="utf-8").splitlines())
        if n > limit:
            out[_name(path)] = n
    return out


def function_lengths(source: str) -> dict[str, int]:
    """Qualified name (``Class.method``, ``outer.inner``) → lines from ``def`` to the last line."""
    out: dict[str, int] = {}

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                name = prefix + child.name
                out[name] = max(out.get(name, 0), (child.end_lineno or child.lineno) - child.lineno + 1)
                visit(child, name + ".")
            elif isinstance(child, ast.ClassDef):
                visit(child, prefix + child.name + ".")
            else:
                visit(child, prefix)

    visit(ast.parse(source), "")
    return out


def long_functions(package: Path = PACKAGE, limit: int = MAX_FUNCTION_LINES) -> dict[str, int]:
    """``path:function`` → its number of lines, for every function over ``limit`` lines."""
    out = {}
    for path in _sources(package):
        for name, n in function_lengths(path.read_text(encoding="utf-8")).items():
            if n > limit:
                out[f"{_name(path)}:{name}"] = n
    return out


def _ruff() -> str:
    found = shutil.which("ruff", path=str(Path(sys.executable).parent)) or shutil.which("ruff")
    if found is None:
        pytest.fail("ruff is not installed: install the test extra (pip install -e '.[test]')")
    return found


def complex_functions(package: Path = PACKAGE) -> dict[str, str]:
    """``path:line`` → ruff's C901 message, for every function over the configured complexity."""
    cmd = [_ruff(), "check", "--config", str(ROOT / "pyproject.toml"), "--select", "C901"]
    cmd += ["--output-format", "json", "--no-cache", str(package)]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)
    if done.returncode not in (0, 1):
        raise RuntimeError(f"ruff failed ({done.returncode}): {done.stderr}")
    found = json.loads(done.stdout or "[]")
    return {f"{_shown(Path(d['filename']))}:{d['location']['row']}": d["message"] for d in found}


def _shown(path: Path) -> str:
    path = path.resolve()
    return path.relative_to(ROOT).as_posix() if path.is_relative_to(ROOT) else path.as_posix()


def _listing(found: dict[str, object]) -> str:
    return "\n".join(f"  {k}: {v}" for k, v in sorted(found.items()))


def test_the_readers_count_what_they_should(tmp_path: Path) -> None:
    source = (
        "def f():\n    return 1\n\n\n"
        "class A:\n    @staticmethod\n    def g():\n        def h():\n            pass\n\n        return h\n"
    )
    assert function_lengths(source) == {"f": 2, "A.g": 5, "A.g.h": 2}
    (tmp_path / "big.py").write_text("x = 1\n" * (MAX_MODULE_LINES + 1), encoding="utf-8")
    (tmp_path / "small.py").write_text("x = 1\n" * MAX_MODULE_LINES, encoding="utf-8")
    assert list(long_modules(tmp_path).values()) == [MAX_MODULE_LINES + 1]


def test_ruff_reads_the_complexity_limit_from_pyproject(tmp_path: Path) -> None:
    text = (ROOT / "pyproject.toml").read_text(encoding="utf-8")
    assert f"max-complexity = {MAX_COMPLEXITY}" in text
    # a function of complexity MAX_COMPLEXITY + 1 (one path, plus one per `if`) is found, one of
    # MAX_COMPLEXITY is not
    for n_if, expected in ((MAX_COMPLEXITY, 1), (MAX_COMPLEXITY - 1, 0)):
        body = "".join(f"    if x == {i}:\n        return {i}\n" for i in range(n_if))
        folder = tmp_path / str(n_if)
        folder.mkdir()
        (folder / "m.py").write_text(f"def f(x):\n{body}    return -1\n", encoding="utf-8")
        assert len(complex_functions(folder)) == expected


def test_no_module_over_400_lines() -> None:
    found = long_modules()
    assert not found, f"modules over {MAX_MODULE_LINES} lines (split them by responsibility):\n" + _listing(found)


def test_no_function_over_60_lines() -> None:
    found = long_functions()
    assert not found, f"functions over {MAX_FUNCTION_LINES} lines (split them into named steps):\n" + _listing(found)


def test_no_function_of_complexity_over_15() -> None:
    found = complex_functions()
    assert not found, f"functions of cyclomatic complexity over {MAX_COMPLEXITY}:\n" + _listing(found)


if __name__ == "__main__":
    for title, found in (
        (f"modules over {MAX_MODULE_LINES} lines", long_modules()),
        (f"functions over {MAX_FUNCTION_LINES} lines", long_functions()),
        (f"functions of complexity over {MAX_COMPLEXITY}", complex_functions()),
    ):
        print(f"{title}: {len(found)}")
        print(_listing(found))
