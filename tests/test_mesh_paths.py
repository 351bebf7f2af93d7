"""Nothing outside a package folder (or the URDF's own folder) is opened for meshes, and every
meshcat server binds loopback only."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from armtrack.errors import ArmtrackFileNotFoundError, ConfigError, UnsafePathError
from armtrack.models import paper_arm_urdf
from armtrack.robot import Robot
from armtrack.viz.scene import check_collada_textures

STL = (
    "solid t\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex 0 1 0\nendloop\nendfacet\nendsolid t\n"
)
OPENED: list[str] = []


def _audit(event: str, args: tuple) -> None:
    if event == "open" and isinstance(args[0], (str, bytes, os.PathLike)):
        OPENED.append(os.fsdecode(args[0]))


sys.addaudithook(_audit)


@pytest.fixture()
def layout(tmp_path: Path) -> dict[str, Path]:
    """pkgs/arm/{urdf/arm.urdf, meshes/link.stl}, a secret STL beside pkgs, a symlink to it."""
    pkgs = tmp_path / "pkgs"
    (pkgs / "arm" / "urdf").mkdir(parents=True)
    (pkgs / "arm" / "meshes").mkdir()
    (pkgs / "arm" / "meshes" / "link.stl").write_text(STL)
    secret = tmp_path / "secret" / "secret.stl"
    secret.parent.mkdir()
    secret.write_text(STL)
    (pkgs / "arm" / "meshes" / "link_to_secret.stl").symlink_to(secret)
    return {"pkgs": pkgs, "urdf_dir": pkgs / "arm" / "urdf", "secret": secret}


def _robot(layout: dict[str, Path], filename: str) -> Robot:
    text = (
        paper_arm_urdf()
        .read_text()
        .replace('<cylinder radius="0.025" length="0.5"/>', f'<mesh filename="{filename}"/>', 1)
    )
    path = layout["urdf_dir"] / "arm.urdf"
    path.write_text(text)
    return Robot.from_urdf(path, package_dirs=[layout["pkgs"]])


def _mesh_paths(robot: Robot) -> list[str]:
    return [g.meshPath for g in robot.visual_model().geometryObjects if g.meshPath.endswith(".stl")]


@pytest.mark.parametrize(
    ("filename", "match"),
    [
        ("package://arm/../../secret/secret.stl", r"outside its package folder"),
        ("package://arm/meshes/link_to_secret.stl", r"resolves to .*secret\.stl, outside its package folder"),
        ("file://{secret}", r"outside the URDF's folder"),
        ("{secret}", r"is an absolute path"),
        ("../../../secret/secret.stl", r"outside the URDF's folder"),
        ("http://example.com/x.stl", r"has a scheme armtrack does not read"),
        ("package://../secret/secret.stl", r"not of the form package://NAME/PATH"),
        ("file://../secret.stl", r"a file:// URL needs an absolute path"),
        ("package://arm/meshes", r"is not a regular file"),
    ],
)
def test_mesh_outside_its_folder_is_never_opened(layout: dict[str, Path], filename: str, match: str) -> None:
    robot = _robot(layout, filename.format(secret=layout["secret"]))
    OPENED.clear()
    with pytest.raises(UnsafePathError, match=match) as info:
        robot.visual_model()
    assert isinstance(info.value, PermissionError)
    assert not [p for p in OPENED if "secret" in p]


def test_mesh_inside_the_package_loads(layout: dict[str, Path]) -> None:
    robot = _robot(layout, "package://arm/meshes/link.stl")
    assert _mesh_paths(robot) == [str((layout["pkgs"] / "arm" / "meshes" / "link.stl").resolve())]


def test_relative_mesh_inside_the_urdf_folder_loads(layout: dict[str, Path]) -> None:
    (layout["urdf_dir"] / "local.stl").write_text(STL)
    robot = _robot(layout, "local.stl")
    assert _mesh_paths(robot) == [str((layout["urdf_dir"] / "local.stl").resolve())]


def test_missing_package_and_missing_mesh(layout: dict[str, Path]) -> None:
    with pytest.raises(ArmtrackFileNotFoundError, match=r"not found in package 'arm'"):
        _robot(layout, "package://arm/meshes/none.stl").visual_model()
    text = (
        paper_arm_urdf()
        .read_text()
        .replace('<cylinder radius="0.025" length="0.5"/>', '<mesh filename="package://arm/m.stl"/>', 1)
    )
    path = layout["urdf_dir"] / "b.urdf"
    path.write_text(text)
    with pytest.raises(ArmtrackFileNotFoundError, match=r"no package folder was given"):
        Robot.from_urdf(path).visual_model()


def test_device_is_not_a_mesh(layout: dict[str, Path]) -> None:
    (layout["pkgs"] / "arm" / "meshes" / "zero.stl").symlink_to("/dev/zero")
    with pytest.raises(UnsafePathError, match=r"outside its package folder"):
        _robot(layout, "package://arm/meshes/zero.stl").visual_model()


def test_collada_texture_outside_the_mesh_folder(tmp_path: Path) -> None:
    dae = tmp_path / "m.dae"
    dae.write_text(
        '<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema"><library_images><image id="i">'
        "<init_from>../../etc/passwd</init_from></image></library_images></COLLADA>"
    )
    OPENED.clear()
    with pytest.raises(UnsafePathError, match=r"texture '\.\./\.\./etc/passwd' resolves to .*not a file inside"):
        check_collada_textures(str(dae))
    assert "/etc/passwd" not in OPENED


# ------------------------------------------------------------------ servers bind loopback only
@pytest.mark.parametrize("url", ["tcp://0.0.0.0:6123", "tcp://*:6123"])
def test_server_refuses_a_non_loopback_zmq_url(url: str) -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "armtrack.viz.server", "--zmq-url", url],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)},
    )
    assert proc.returncode == 2
    assert "give tcp://127.0.0.1:PORT" in proc.stderr and "listens on 127.0.0.1 only" in proc.stderr


def test_bridge_refuses_a_non_loopback_zmq_url() -> None:
    from armtrack.viz.server import LoopbackBridge

    with pytest.raises(ConfigError, match=r"zmq_url 'tcp://0\.0\.0\.0:6124'"):
        LoopbackBridge(zmq_url="tcp://0.0.0.0:6124")
