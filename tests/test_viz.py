"""The meshcat viewer against a real meshcat server on 127.0.0.1, and the standalone HTML replay.

The scene a server holds is read back from its standalone HTML: every scene command is embedded
there as a base64 msgpack blob, exactly as the browser receives it. The paper arm's animated
poses are checked against its planar forward kinematics written out by hand; the browser test
renders the exported file in headless Chromium with the network cut off.
"""

from __future__ import annotations

import base64
import dataclasses
import os
import re
import shutil
import socket
import subprocess
import sys
from pathlib import Path
from typing import ClassVar
from urllib.parse import urlsplit

import numpy as np
import psutil
import pytest
import umsgpack

from armtrack import Robot, paper_case, simulate
from armtrack.errors import ConfigError, OverwriteError, ShapeError, ViewerError
from armtrack.trajectories import Spline
from armtrack.viz import GHOST_OPACITY, Viewer, export_html, html_string

PANDA_FINGERS = ("panda_finger_joint1", "panda_finger_joint2")
FPS = 30
L1, LC = 0.5, 0.25  # paper arm: link-1 length and centre-of-link distance (m), as in its URDF

COMMAND = re.compile(r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)")


def commands(document: str) -> list[dict]:
    """The meshcat scene commands embedded in a standalone HTML document."""
    return [umsgpack.unpackb(base64.b64decode(blob)) for blob in COMMAND.findall(document)]


def objects(document: str) -> dict[str, dict]:
    return {c["path"]: c["object"] for c in commands(document) if c["type"] == "set_object"}


def animation(document: str, fps: int = FPS) -> dict[str, dict[str, list]]:
    """path → track name (``.position``/``.quaternion``) → list of key values, in time order."""
    (cmd,) = [c for c in commands(document) if c["type"] == "set_animation"]
    out = {}
    for anim in cmd["animations"]:
        assert anim["clip"]["fps"] == fps
        out[anim["path"]] = {
            t["name"]: [k["value"] for k in sorted(t["keys"], key=lambda k: k["time"])] for t in anim["clip"]["tracks"]
        }
    return out


# ---------------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def paper_result(paper):
    # Case 1 with a non-zero initial error so that the robot and its ghost are apart early on
    return simulate(paper, paper_case(1), t_final=4.0, q0=[0.4, -0.3], output_dt=0.01)


@pytest.fixture(scope="module")
def paper_viewer(paper, paper_result):
    with Viewer(paper) as viewer:
        viewer.replay(paper_result, fps=FPS)
        yield viewer


@pytest.fixture(scope="module")
def paper_html(paper, paper_result) -> str:
    return html_string(paper, paper_result, fps=FPS)


@pytest.fixture(scope="module")
def panda_html(panda) -> str:
    theta0 = panda.to_coordinates(panda.reference_configuration())
    lo, hi = panda.position_limits
    goal = np.clip(theta0 + 0.3, lo + 0.05, hi - 0.05)
    result = simulate(panda, Spline([0.0, 1.0], np.stack([theta0, goal])), t_final=1.0, q0=theta0, output_dt=0.01)
    return html_string(panda, result, fps=FPS)


# ---------------------------------------------------------------------------------------- loopback
def test_server_listens_on_loopback_only(paper_viewer) -> None:
    web, zmq_url = urlsplit(paper_viewer.url), urlsplit(paper_viewer.zmq_url)
    assert web.scheme == "http" and web.hostname == "127.0.0.1"
    assert zmq_url.scheme == "tcp" and zmq_url.hostname == "127.0.0.1"
    listening = [
        c.laddr for c in psutil.Process(paper_viewer.server_pid).net_connections(kind="inet") if c.status == "LISTEN"
    ]
    assert {a.port for a in listening} == {web.port, zmq_url.port}
    assert {a.ip for a in listening} == {"127.0.0.1"}, f"the server listens on {listening}"
    with socket.create_connection(("127.0.0.1", web.port), timeout=2):
        pass
    # from any other address of this machine the ports are closed
    others = [
        a.address
        for addrs in psutil.net_if_addrs().values()
        for a in addrs
        if a.family == socket.AF_INET and not a.address.startswith("127.")
    ]
    for address in others:
        for port in (web.port, zmq_url.port):
            with pytest.raises(ConnectionRefusedError):
                socket.create_connection((address, port), timeout=2)


def test_second_viewer_shares_the_server_and_leaves_it_running(paper, paper_viewer) -> None:
    with Viewer(paper, zmq_url=paper_viewer.zmq_url) as other:
        assert other.server_pid is None
        assert other.url == paper_viewer.url
    assert psutil.Process(paper_viewer.server_pid).is_running()


def test_close_stops_the_server(paper) -> None:
    viewer = Viewer(paper)
    process = psutil.Process(viewer.server_pid)
    viewer.close()
    viewer.close()  # a second close does nothing
    assert not process.is_running()  # close() waits for the server to exit
    with pytest.raises(ViewerError, match="closed"):
        viewer.show(np.zeros(2))


def test_a_server_that_cannot_start_says_why() -> None:
    from armtrack.viz.server_process import ServerProcess

    with socket.socket() as busy:  # hold a port so that the server cannot bind its ZeroMQ socket
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(ViewerError, match=r"exited with code \d+ before it was ready \(.*Address already in use"):
            ServerProcess(zmq_url=f"tcp://127.0.0.1:{port}")


SERVE = """
import json, sys
from armtrack import Robot, SimulationResult
from armtrack.viz import serve_replay
result = SimulationResult.from_dict(json.load(open(sys.argv[1])))
serve_replay(Robot.paper_arm(), result)
"""


def test_serve_replay_prints_the_url_serves_the_page_and_stops_on_ctrl_c(paper_result, tmp_path) -> None:
    import signal
    import urllib.request

    paper_result.resample(0.1).to_json(tmp_path / "result.json")
    proc = subprocess.Popen(
        [sys.executable, "-c", SERVE, str(tmp_path / "result.json")], stdout=subprocess.PIPE, text=True
    )
    try:
        line = proc.stdout.readline()
        match = re.search(r"at (http://127\.0\.0\.1:\d+/static/)", line)
        assert match, f"no URL in {line!r}"
        with urllib.request.urlopen(match.group(1), timeout=10) as page:
            assert page.status == 200
            assert "MeshCat" in page.read().decode()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=20) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


# ---------------------------------------------------------------------------------------- scene
def test_paper_arm_scene_has_its_primitives_and_a_transparent_ghost(paper_html) -> None:
    objs = objects(paper_html)
    kinds = {path: [g["type"] for g in obj["geometries"]] for path, obj in objs.items()}
    assert kinds["/meshcat/robot/visuals/base_link_0"] == ["BoxGeometry"]
    assert kinds["/meshcat/robot/visuals/link1_0"] == ["CylinderGeometry"]
    assert kinds["/meshcat/robot/visuals/link2_0"] == ["CylinderGeometry"]
    # the cylinders have the URDF's size: radius 0.025 m, length 0.5 m
    (cyl,) = objs["/meshcat/robot/visuals/link1_0"]["geometries"]
    assert (cyl["radiusTop"], cyl["height"]) == pytest.approx((0.025, 0.5))
    # the ghost repeats the moving links only, transparent
    ghost = sorted(p for p in objs if p.startswith("/meshcat/reference/"))
    assert ghost == ["/meshcat/reference/visuals/link1_0", "/meshcat/reference/visuals/link2_0"]
    for path in ghost:
        (material,) = objs[path]["materials"]
        assert material["transparent"] is True
        assert material["opacity"] == pytest.approx(GHOST_OPACITY)
    for path in ("/meshcat/robot/visuals/link1_0", "/meshcat/robot/visuals/link2_0"):
        assert objs[path]["materials"][0]["opacity"] == 1.0


def _link_centres(q1: np.ndarray, q2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centres of the two links (m): the arm turns about x and lies along +y at q = 0."""
    u1 = np.stack([np.zeros_like(q1), np.cos(q1), np.sin(q1)], axis=1)
    u12 = np.stack([np.zeros_like(q1), np.cos(q1 + q2), np.sin(q1 + q2)], axis=1)
    return LC * u1, L1 * u1 + LC * u12


def test_animation_follows_the_run_and_the_ghost_the_reference(paper_result, paper_html) -> None:
    tracks = animation(paper_html)
    assert set(tracks) == {
        "/meshcat/robot/visuals/link1_0",
        "/meshcat/robot/visuals/link2_0",
        "/meshcat/reference/visuals/link1_0",
        "/meshcat/reference/visuals/link2_0",
    }
    ts = np.arange(4 * FPS + 1) / FPS  # 4 s at 30 frames per second, both ends included
    # actual robot: the run's joint positions at the frame times
    q = np.stack([np.interp(ts, paper_result.t, paper_result.q[:, j]) for j in range(2)], axis=1)
    c1, c2 = _link_centres(q[:, 0], q[:, 1])
    np.testing.assert_allclose(tracks["/meshcat/robot/visuals/link1_0"][".position"], c1, atol=1e-9)
    np.testing.assert_allclose(tracks["/meshcat/robot/visuals/link2_0"][".position"], c2, atol=1e-9)
    # ghost: Case 1's reference q_d(t) = 1.25 − 1.25 e^(−t) for both joints
    qd = 1.25 - 1.25 * np.exp(-ts)
    d1, d2 = _link_centres(qd, qd)
    np.testing.assert_allclose(tracks["/meshcat/reference/visuals/link1_0"][".position"], d1, atol=1e-4)
    np.testing.assert_allclose(tracks["/meshcat/reference/visuals/link2_0"][".position"], d2, atol=1e-4)
    # orientation of link 2's cylinder: a turn about x by q1 + q2 − π/2 (its axis is +y in the link)
    quat = np.array(tracks["/meshcat/robot/visuals/link2_0"][".quaternion"])  # (x, y, z, w)
    angle = q[:, 0] + q[:, 1] - np.pi / 2
    expected = np.stack([np.sin(angle / 2), 0 * angle, 0 * angle, np.cos(angle / 2)], axis=1)
    signs = np.sign(np.sum(quat * expected, axis=1))[:, None]
    np.testing.assert_allclose(quat * signs, expected, atol=1e-9)
    # the robot starts away from its reference: the ghost is visible apart from it
    assert np.linalg.norm(c2[0] - d2[0]) > 0.2


def test_replay_without_ghost_hides_it(paper, paper_result) -> None:
    with Viewer(paper) as viewer:
        assert viewer.replay(paper_result, ghost=False, fps=10) == 41  # 4 s at 10 frames/s + 1
        cmds = commands(viewer.static_html())
    assert not any(c["path"].startswith("/meshcat/reference") for c in cmds if c["type"] == "set_object")
    (anim,) = [c for c in cmds if c["type"] == "set_animation"]
    assert all(a["path"].startswith("/meshcat/robot/") for a in anim["animations"])


def test_panda_scene_carries_its_meshes(panda, panda_html) -> None:
    assert panda.nv == 7
    objs = objects(panda_html)
    names = [f"panda_link{i}_0" for i in range(8)] + ["panda_hand_0", "panda_leftfinger_0", "panda_rightfinger_0"]
    for name in names:
        obj = objs[f"/meshcat/robot/visuals/{name}"]["object"]
        assert obj["type"] == "_meshfile_object" and obj["format"] == "dae"
        assert "<COLLADA" in obj["data"]
    # the ghost: the same meshes as plain geometry, so that its transparent material applies
    for name in names[1:]:
        obj = objs[f"/meshcat/reference/visuals/{name}"]
        (geometry,) = obj["geometries"]
        assert geometry["type"] in ("_meshfile", "_meshfile_geometry") and geometry["format"] == "dae"
        assert obj["materials"][0]["opacity"] == pytest.approx(GHOST_OPACITY)
    assert "/meshcat/reference/visuals/panda_link0_0" not in objs
    tracks = animation(panda_html)
    assert len(tracks) == 2 * 10  # ten moving meshes, robot and ghost
    assert all(len(tr[".position"]) == FPS + 1 for tr in tracks.values())


def test_show_accepts_configurations_and_coordinates() -> None:
    kinova = Robot.from_example("kinova")  # nq = 9, nv = 6
    with Viewer(kinova) as viewer:
        viewer.show(kinova.neutral(), q_ref=np.full(6, 0.3))
        with pytest.raises(ShapeError, match=r"shape \(9,\) or joint coordinates of shape \(6,\)"):
            viewer.show(np.zeros(7))


def test_notebook_views_embed_the_live_url_or_the_whole_scene(paper_viewer) -> None:
    live = paper_viewer.jupyter_cell(height=300).data
    assert f'src="{paper_viewer.url}"' in live and "300px" in live
    from html.parser import HTMLParser

    class Iframes(HTMLParser):
        srcdocs: ClassVar[list[str]] = []

        def handle_starttag(self, tag, attrs):
            if tag == "iframe":
                self.srcdocs.append(dict(attrs)["srcdoc"])

    Iframes().feed(paper_viewer.render().data)
    (document,) = Iframes.srcdocs  # the whole document survives as one attribute value
    assert document == paper_viewer.static_html()


# ---------------------------------------------------------------------------------------- bad input
def test_bad_input_is_refused(paper, paper_viewer, paper_result) -> None:
    other_result = dataclasses.replace(paper_result, joint_names=("shoulder", "elbow"))
    with pytest.raises(ConfigError, match="computed for joints"):
        paper_viewer.replay(other_result)
    with pytest.raises(ConfigError, match="fps must be a positive number"):
        paper_viewer.replay(paper_result, fps=0)
    with pytest.raises(ConfigError, match="loopback"):
        Viewer(paper, zmq_url="tcp://192.0.2.1:6000")
    with socket.socket() as s:  # a free port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(ViewerError, match="no meshcat server answers"):
        Viewer(paper, zmq_url=f"tcp://127.0.0.1:{port}")


# ---------------------------------------------------------------------------------------- HTML export
def test_export_html_is_standalone_and_never_overwrites(paper, paper_result, tmp_path) -> None:
    path = export_html(paper, paper_result, tmp_path / "replay.html", fps=FPS)
    document = path.read_text(encoding="utf-8")
    assert "MeshCat.Viewer" in document
    assert "/meshcat/robot/visuals/link2_0" in objects(document)
    assert len(animation(document)) == 4
    assert not re.search(r"<script[^>]*\bsrc\s*=", document, re.I)
    assert not re.search(r"<link[^>]*\bhref\s*=", document, re.I)
    # the only URLs in the page are XML namespace names, which are never fetched
    assert set(re.findall(r"https?://([^/\"'\s]+)", document)) <= {"www.w3.org"}
    with pytest.raises(OverwriteError, match="exists; pass overwrite=True"):
        export_html(paper, paper_result, path)
    assert export_html(paper, paper_result, path, fps=10, overwrite=True) == path
    tracks = animation(path.read_text(encoding="utf-8"), fps=10)
    assert all(len(track[".position"]) == 41 for track in tracks.values())  # 4 s at 10 frames/s + 1
    with pytest.raises(ConfigError, match="does not exist"):
        export_html(paper, paper_result, tmp_path / "missing" / "replay.html")
    with pytest.raises(ConfigError, match="is a folder; give a file name"):
        export_html(paper, paper_result, tmp_path, overwrite=True)


# ---------------------------------------------------------------------------------------- browser
CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    # WebGL on the CPU: SwiftShader through ANGLE (plain --use-gl=swiftshader renders a blank page)
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    # no network at all: the page must be complete by itself
    "--proxy-server=127.0.0.1:9",
    "--host-resolver-rules=MAP * ~NOTFOUND",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=800,600",
    "--virtual-time-budget=5000",
]


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed; CI installs the Debian package `chromium` (see .ci/run)")
        pytest.skip("chromium is not installed (apt-get install chromium)")
    return exe


def _screenshot(exe: str, page: Path, png: Path, profile: Path) -> np.ndarray:
    from PIL import Image

    subprocess.run(
        [exe, *CHROMIUM_FLAGS, f"--user-data-dir={profile}", f"--screenshot={png}", page.as_uri()],
        check=True,
        capture_output=True,
        timeout=120,
    )
    return np.asarray(Image.open(png).convert("RGB"), dtype=int)


@pytest.mark.browser
def test_exported_replay_renders_the_robot_in_chromium(paper, paper_result, tmp_path) -> None:
    exe = _chromium()
    export_html(paper, paper_result, tmp_path / "replay.html", fps=FPS)
    with Viewer(paper) as viewer:  # the same scene, camera and animation, with the robot hidden
        viewer.replay(paper_result, fps=FPS)
        viewer.set_visible(robot=False, ghost=False)
        (tmp_path / "empty.html").write_text(viewer.static_html(), encoding="utf-8")
    shot = _screenshot(exe, tmp_path / "replay.html", tmp_path / "replay.png", tmp_path / "profile")
    empty = _screenshot(exe, tmp_path / "empty.html", tmp_path / "empty.png", tmp_path / "profile")
    # WebGL drew the scene: meshcat's background is a vertical colour gradient (a blank page is one colour)
    assert len(np.unique(empty.reshape(-1, 3), axis=0)) > 100
    # the robot covers part of the picture: pixels that differ from the robot-less scene
    robot = np.abs(shot - empty).sum(axis=2) > 60
    assert robot.mean() > 0.003, f"only {robot.mean():.4%} of the pixels show the robot"
    # among them the orange of link 2 (URDF colour 0.85 0.4 0.15)
    r, g, b = shot[..., 0], shot[..., 1], shot[..., 2]
    orange = robot & (r > g + 40) & (g > b) & (r > 120)
    assert orange.sum() > 200
