"""mypy on the package, with the settings of ``[tool.mypy]`` in pyproject.toml (``make test`` runs
it through this test; it takes about a minute, less with a warm ``.mypy_cache``).

The package is not yet clean: the errors mypy finds today are counted per module and per error
code in ``tests/mypy_baseline.json``, and this test fails when any count grows (a new error in
code you wrote or touched). When you fix errors, lower the counts with
``python tests/test_types.py --update`` and commit the baseline: the counts only go down.
Run as a script without ``--update`` it prints the counts against the baseline.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
BASELINE = Path(__file__).with_name("mypy_baseline.json")
ERROR = re.compile(r"^(?P<path>[^:\s]+\.py):\d+: error: .*\[(?P<code>[a-z-]+)\]$")


def mypy_errors() -> Counter[str]:
    """``"path [code]"`` → number of mypy errors, for the package as pyproject.toml configures it."""
    pytest.importorskip("mypy", reason="mypy is in the test extra: pip install -e '.[test]'")
    done = subprocess.run(
        [sys.executable, "-m", "mypy", "--no-color-output", "--no-error-summary", "--show-error-codes"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    )
    if done.returncode not in (0, 1):
        raise RuntimeError(f"mypy failed to run ({done.returncode}):\n{done.stdout[-3000:]}{done.stderr[-3000:]}")
    found: Counter[str] = Counter()
    for line in done.stdout.splitlines():
        match = ERROR.match(line.strip())
        if match:
            found[f"{match['path']} [{match['code']}]"] += 1
    if done.returncode == 1 and not found:
        raise RuntimeError(f"mypy reported errors this test cannot read:\n{done.stdout[-3000:]}")
    return found


def baseline() -> dict[str, int]:
    return json.loads(BASELINE.read_text(encoding="utf-8"))


def grown(found: Counter[str], allowed: dict[str, int]) -> dict[str, str]:
    """Every module and code whose count is above the baseline's, as ``"found (allowed)"``."""
    return {k: f"{n} (baseline {allowed.get(k, 0)})" for k, n in sorted(found.items()) if n > allowed.get(k, 0)}


def test_the_reader_and_the_comparison() -> None:
    assert ERROR.match('src/armtrack/a.py:3: error: Item "None" has no attribute "x"  [union-attr]')
    assert not ERROR.match("src/armtrack/a.py:3: note: Possible overload variants:")
    found = Counter({"a.py [arg-type]": 2, "b.py [index]": 1})
    assert grown(found, {"a.py [arg-type]": 2, "b.py [index]": 3}) == {}
    assert grown(found, {"a.py [arg-type]": 1}) == {
        "a.py [arg-type]": "2 (baseline 1)",
        "b.py [index]": "1 (baseline 0)",
    }


@pytest.mark.slow
def test_mypy_finds_no_error_beyond_the_baseline() -> None:
    more = grown(mypy_errors(), baseline())
    listing = "\n".join(f"  {k}: {v}" for k, v in more.items())
    assert not more, f"mypy finds new errors (run `python -m mypy` to see them):\n{listing}"


if __name__ == "__main__":
    counts = mypy_errors()
    if "--update" in sys.argv[1:]:
        old = baseline() if BASELINE.exists() else {}
        raised = grown(counts, old) if old else {}
        if raised:
            sys.exit("refusing to raise the baseline; fix these first:\n" + "\n".join(raised))
        BASELINE.write_text(json.dumps(dict(sorted(counts.items())), indent=1) + "\n", encoding="utf-8")
        print(f"{BASELINE.name}: {sum(counts.values())} errors in {len(counts)} module × code pairs")
    else:
        allowed = baseline()
        print(f"mypy: {sum(counts.values())} errors (baseline {sum(allowed.values())})")
        for key, value in grown(counts, allowed).items():
            print(f"  above the baseline: {key}: {value}")
