"""What was built (issue 23): the build says in one line when it skips the compiled sample
period and records why (the module ``_armtrack_build``); ``armtrack --version`` and summary.json
say which sample period this installation offers and why."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from armtrack.cli import main
from armtrack.simulation import native

ROOT = Path(__file__).resolve().parents[1]


def _configure(tmp_path: Path, **env: str) -> tuple[str, str]:
    """Configure (only) src/native with CMake; its output and the build note it wrote."""
    cmake = shutil.which("cmake")
    if cmake is None:
        pytest.skip("cmake is not installed")
    build = tmp_path / "build"
    proc = subprocess.run([cmake, "-S", str(ROOT / "src" / "native"), "-B", str(build)], capture_output=True,
                          text=True, env={**os.environ, **env}, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    return proc.stdout + proc.stderr, (build / "_armtrack_build.py").read_text()


@pytest.mark.parametrize(
    ("env", "reason"),
    [
        ({"ARMTRACK_NO_NATIVE": "1"}, "ARMTRACK_NO_NATIVE=1 was set at install"),
        ({"ARMTRACK_NO_NATIVE": "", "CXX": "/nonexistent/c++"}, "no C++ compiler was found at install"),
    ],
)
def test_a_skipped_build_says_so_in_one_line_and_records_why(tmp_path: Path, env, reason: str) -> None:
    output, note = _configure(tmp_path, **env)
    lines = [line for line in output.splitlines() if "compiled sample period" in line]
    assert lines == [f"armtrack: the compiled sample period is not built ({reason}); armtrack will run its Python path"]
    namespace: dict = {}
    exec(note, namespace)
    assert namespace["COMPILED"] is False and namespace["REASON"] == reason


def _version(tmp_path: Path, note: str | None, block_native: bool, **env: str) -> str:
    """``armtrack --version`` in a fresh interpreter, with a build note of our own (or the
    installed one) and, when asked, the compiled module made unimportable. Our note is placed
    in ``sys.modules``: an editable install's import finder would serve the installed note ahead
    of any folder on ``sys.path``."""
    own_note = (
        "import types\n"
        "note = types.ModuleType('_armtrack_build')\n"
        f"exec({note!r}, note.__dict__)\n"
        "sys.modules['_armtrack_build'] = note\n"
    )
    code = (
        "import sys\n"
        + (own_note if note is not None else "")
        + ("sys.modules['_armtrack_native'] = None\n" if block_native else "")
        + "from armtrack.cli import main\nsys.exit(main(['--version']))\n"
    )
    full_env = {k: v for k, v in os.environ.items() if k != "ARMTRACK_NO_NATIVE"} | env
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=full_env, timeout=300)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def test_version_says_why_there_is_no_compiled_sample_period(tmp_path: Path) -> None:
    note = 'COMPILED = False\nREASON = "no C++ compiler was found at install"\n'
    out = _version(tmp_path, note, block_native=True)
    assert out.splitlines()[0].startswith("armtrack ") and "Pinocchio" in out.splitlines()[0]
    assert out.splitlines()[1] == (
        "sample period: Python only: the compiled sample period was not built: no C++ compiler was found at install"
    )
    out = _version(tmp_path, None, block_native=False, ARMTRACK_NO_NATIVE="1")
    assert out.splitlines()[1] == "sample period: Python only: disabled by ARMTRACK_NO_NATIVE"


@pytest.mark.skipif(native.module() is None, reason="the compiled sample period is not built here")
def test_version_names_the_compiled_sample_period_and_its_pinocchio(tmp_path: Path) -> None:
    import pinocchio as pin

    out = _version(tmp_path, None, block_native=False)
    want = f"sample period: compiled (C++): _armtrack_native is installed, built against Pinocchio {pin.__version__}"
    assert out.splitlines()[1] == want


def test_summary_says_which_sample_period_is_available_and_which_ran(tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert main(["-q", "track", "--robot", "paper_arm", "--trajectory", "paper2", "--mode", "sampled",
                 "--t-final", "0.5", "--out", str(out)]) == 0  # fmt: skip
    summary = json.loads((out / "summary.json").read_text())
    assert summary["sample_period_available"] == native.status()
    assert summary["sample_period_available"]["available"] in ("compiled", "python")
    assert summary["sample_period"]["implementation"] == summary["sample_period_available"]["available"]
