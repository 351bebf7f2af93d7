"""The wheel and the sdist build, and the installed wheel runs on its own (issue 13, §1).

Approach: ``python -m build --no-isolation`` (offline: the build backend comes from the test
environment) makes the sdist and the wheel. A fresh virtualenv gets armtrack **only from the
wheel** (``pip install --no-deps``); its dependencies (Pinocchio, numpy, …) are reached through
a ``.pth`` file that adds the test environment's site-packages after the virtualenv's own, so
nothing is downloaded. The test then checks that ``armtrack`` is imported from the virtualenv
(not from the source tree) and runs ``armtrack paper`` and ``armtrack track --robot panda``
from a folder outside the repository, so the URDF and the package data must come from the wheel.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import sysconfig
import tarfile
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

# on one worker (`make test` distributes with --dist loadgroup, one test at a time otherwise):
# the wheel is built once (its module fixture), not once per worker
pytestmark = [pytest.mark.slow, pytest.mark.wheel, pytest.mark.xdist_group("wheel")]


def _run(cmd: list[str], cwd: Path, env: dict[str, str] | None = None, timeout: float = 300) -> str:
    proc = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, f"{' '.join(cmd)}\nstdout:\n{proc.stdout}\nstderr:\n{proc.stderr}"
    return proc.stdout


@pytest.fixture(scope="module")
def dist(tmp_path_factory) -> Path:
    pytest.importorskip("build")
    pytest.importorskip("scikit_build_core")  # the build backend of pyproject.toml, used offline
    out = tmp_path_factory.mktemp("dist")
    # the compiled sample period is built (and tested) by the editable install; this wheel is the
    # Python-only one, in a build folder of its own so that parallel builds cannot collide
    env = {**os.environ, "ARMTRACK_NO_NATIVE": "1"}
    cmd = [sys.executable, "-m", "build", "--no-isolation", f"-Cbuild-dir={out / 'cmake'}", "--outdir", str(out)]
    _run([*cmd, str(ROOT)], cwd=ROOT, env=env)
    return out


@pytest.fixture(scope="module")
def venv(dist, tmp_path_factory) -> Path:
    env_dir = tmp_path_factory.mktemp("venv")
    _run([sys.executable, "-m", "venv", "--without-pip", str(env_dir)], cwd=env_dir)
    python = env_dir / "bin" / "python"
    query = "import sysconfig; print(sysconfig.get_paths()['purelib'])"
    site = Path(_run([str(python), "-c", query], cwd=env_dir).strip())
    deps = sysconfig.get_paths()["purelib"]  # the test environment's dependencies, after the venv's own
    # the test environment's site-packages and its .pth files (cmeel's puts Pinocchio on the path),
    # except an editable install's, which would point `import armtrack` back at the source tree
    # (one line, run by site.addpackage: names are looked up inside the comprehension's own scope)
    line = (
        f"import sys; sys.path.append({deps!r}); "
        f"[__import__('site').addpackage({deps!r}, n, None) for n in sorted(__import__('os').listdir({deps!r})) "
        "if n.endswith('.pth') and not n.lstrip('_').startswith('editable')]\n"
    )
    (site / "_armtrack_test_deps.pth").write_text(line)
    wheel = next(dist.glob("armtrack-*.whl"))
    pip = [sys.executable, "-m", "pip", "--python", str(python), "install", "--no-deps", "--no-index", "-q"]
    _run([*pip, str(wheel)], cwd=env_dir)
    return env_dir


def _clean_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["MPLBACKEND"] = "Agg"
    return env


def test_wheel_and_sdist_carry_the_urdf_and_the_release_files(dist):
    wheel = next(dist.glob("armtrack-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    assert "armtrack/_urdf/two_link_arm.urdf" in names
    assert "armtrack/_urdf/two_link_arm.xml" in names  # the MJCF twin
    assert "armtrack/py.typed" in names
    # the build's record of what it built: this wheel was built with ARMTRACK_NO_NATIVE=1
    note = zipfile.ZipFile(wheel).read("_armtrack_build.py").decode()
    assert "COMPILED = False" in note and 'REASON = "ARMTRACK_NO_NATIVE=1 was set at install"' in note
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    entry_points = next(n for n in names if n.endswith("entry_points.txt"))
    assert "armtrack = armtrack.cli:main" in zipfile.ZipFile(wheel).read(entry_points).decode()
    sdist = next(dist.glob("armtrack-*.tar.gz"))
    with tarfile.open(sdist) as tar:
        members = {m.split("/", 1)[1] for m in tar.getnames() if "/" in m}
    for path in ("urdf/two_link_arm.urdf", "LICENSE", "CHANGELOG.md", "CITATION.cff", "src/armtrack/__init__.py"):
        assert path in members, path


def test_installed_wheel_runs_paper_and_track_outside_the_source_tree(venv, tmp_path):
    python, armtrack = venv / "bin" / "python", venv / "bin" / "armtrack"
    where = _run([str(python), "-c", "import armtrack; print(armtrack.__file__)"], cwd=tmp_path, env=_clean_env())
    assert Path(where.strip()).resolve().is_relative_to(venv.resolve()), where
    assert not Path(where.strip()).resolve().is_relative_to(ROOT / "src")

    _run([str(armtrack), "paper", "--out", "paper", "--case", "1", "--t-final", "6"], cwd=tmp_path, env=_clean_env())
    summary = json.loads((tmp_path / "paper" / "summary.json").read_text())
    assert summary["provenance"]["robot_file"].startswith(str(venv.resolve()))
    assert summary["cases"]["1"]["metrics"]["max_tracking_error"] < 1e-4  # the paper's Case 1 converges
    assert (tmp_path / "paper" / "fig1.png").stat().st_size > 10_000

    cmd = [str(armtrack), "track", "--robot", "panda", "--lock", "panda_finger_joint1", "--lock",
           "panda_finger_joint2", "--trajectory", "sinusoid:amplitude=0.1,frequency=0.25", "--t-final", "1",
           "--out", "panda"]  # fmt: skip
    _run(cmd, cwd=tmp_path, env=_clean_env())
    track = json.loads((tmp_path / "panda" / "summary.json").read_text())
    assert track["settings"]["robot"]["nv"] == 7
    assert (tmp_path / "panda" / "trajectory.csv").is_file()
