"""The documentation site builds with warnings as errors and documents every command and key."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

import pytest

from armtrack.cli import build_parser
from armtrack.experiment import SECTIONS
from armtrack.trajectories.spec import FAMILIES

# on one worker (`make test` distributes with --dist loadgroup, one test at a time otherwise):
# the site is built once (its module fixture), not once per worker
pytestmark = pytest.mark.xdist_group("docs")

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    pytest.importorskip("sphinx")
    pytest.importorskip("myst_parser")
    pytest.importorskip("furo")
    out = tmp_path_factory.mktemp("docs")
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(ROOT / "docs"), str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.mark.slow
@pytest.mark.docs
def test_every_command_and_option_is_on_the_cli_page(site):
    html = (site / "cli.html").read_text(encoding="utf-8")
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for name, parser in sub.choices.items():
        assert f"armtrack {name}" in html
        for action in parser._actions:
            for option in action.option_strings:
                assert option in html, (name, option)


@pytest.mark.slow
@pytest.mark.docs
def test_every_section_key_and_family_is_on_the_toml_page(site):
    html = (site / "toml.html").read_text(encoding="utf-8")
    for section, keys in SECTIONS.items():
        assert f"[{section}]" in html
        for key in keys:
            assert f'<span class="pre">{key}</span>' in html, (section, key)
    # the components' defaults are values with units, not the Python names of constants
    for name in ("PAPER_K1", "PAPER_LAMBDA1", "PAPER_LD", "DEFAULT_FRICTION_VELOCITY", "&lt;class"):
        assert name not in html, name
    for text in (
        "0.01 rad/s",
        "30 N·m·s/rad",
        "2 1/s",
        "the URDF's &lt;dynamics damping&gt;",
        "type = &quot;ideal&quot;",
    ):
        assert text in html, text
    for family in FAMILIES.values():
        assert f"family = &quot;{family.name}&quot;" in html or f'family = "{family.name}"' in html
        for key in family.keys:
            assert f'<span class="pre">{key}</span>' in html, (family.name, key)


@pytest.mark.slow
@pytest.mark.docs
def test_api_gallery_and_derivations_pages_are_built(site):
    assert "armtrack.robot.Robot.mass_matrix" in (site / "api" / "core.html").read_text(encoding="utf-8")
    assert "armtrack.models.mjcf.compare_with_mujoco" in (site / "api" / "models.html").read_text(encoding="utf-8")
    gallery = (site / "gallery.html").read_text(encoding="utf-8")
    for name in ("paper/fig1.png", "paper/fig4.png", "panda/tracking.png"):
        assert f"_gallery/{name}" in gallery
        assert (site / "_gallery" / name).stat().st_size > 10_000
    assert (site / "derivations.html").is_file()
    assert (site / "architecture.html").is_file()
