"""The meshcat viewer of a :class:`~armtrack.robot.Robot` and the replay of a run.

A :class:`Viewer` draws the robot's visual model (primitive shapes and meshes, through
Pinocchio's :class:`pinocchio.visualize.MeshcatVisualizer`) in a meshcat scene. Its
:meth:`Viewer.replay` sends a :class:`~armtrack.simulation.SimulationResult` as a meshcat
animation: the actual robot q(t) solid, the desired robot q_d(t) as a transparent ghost (a
second copy of the visual model, opacity :data:`GHOST_OPACITY`). The browser plays it at the
run's own time scale (1 s of animation per simulated second), sampled at ``fps`` frames per
second; positions between the run's samples are interpolated linearly in joint coordinates.

The server (:mod:`armtrack.viz.server`) listens on 127.0.0.1 only, both its ZeroMQ socket
and its web server. :func:`export_html` writes the scene and the animation into one HTML file
that embeds meshcat's JavaScript and the meshes, and opens offline.
"""

from __future__ import annotations

import contextlib
import io
import math
import socket
import sys
import time
import weakref
from pathlib import Path
from typing import TextIO

import meshcat
import numpy as np
from IPython.display import HTML
from meshcat.animation import Animation

from armtrack.errors import ConfigError, OverwriteError, ShapeError, ViewerError
from armtrack.robot import Robot
from armtrack.simulation.result import SimulationResult
from armtrack.viz.scene import (
    GHOST_COLOR,
    GHOST_NODE,
    GHOST_OPACITY,
    ROBOT_NODE,
    Layer,
    interp_rows,
    moving_geometry,
)
from armtrack.viz.server_process import ServerProcess, check_zmq_url


class Viewer:
    """A meshcat scene showing ``robot``.

    Args:
        robot: the robot; its visual model is loaded with :meth:`Robot.visual_model`.
        zmq_url: ``None`` starts a meshcat server (:mod:`armtrack.viz.server`, listening on
            127.0.0.1 only) owned by this viewer and stopped by :meth:`close`; otherwise the
            ZeroMQ URL (``tcp://127.0.0.1:PORT``) of a running server to connect to.
        open: open :attr:`url` in the default web browser.

    Use it as a context manager, or call :meth:`close`::

        with Viewer(robot) as viewer:
            viewer.replay(result)
            print(viewer.url)
    """

    def __init__(self, robot: Robot, *, zmq_url: str | None = None, open: bool = False) -> None:
        self.robot = robot
        self._geom = robot.visual_model()
        self._server: ServerProcess | None = None
        if zmq_url is None:
            self._server = ServerProcess()
            zmq_url = self._server.zmq_url
        else:
            host, port = check_zmq_url(zmq_url)
            try:
                socket.create_connection((host, port), timeout=2.0).close()
            except OSError as exc:
                raise ViewerError(
                    f"no meshcat server answers at {zmq_url} ({exc}); start one with "
                    "`python -m armtrack.viz.server`, or pass zmq_url=None to start one here"
                ) from exc
        try:
            # meshcat prints the URL when it connects; the viewer exposes it as .url instead
            with contextlib.redirect_stdout(io.StringIO()):
                self._vis = meshcat.Visualizer(zmq_url=zmq_url)
        except BaseException:
            if self._server is not None:
                self._server.close()
            raise
        self._zmq_url = zmq_url
        self._finalizer = weakref.finalize(self, Viewer._cleanup, self._vis, self._server)
        try:
            self._robot_layer = Layer(self._vis, robot, self._geom, ROBOT_NODE, ghost=False)
            self._ghost_layer: Layer | None = None
            self._set_camera()
            self._robot_layer.display(robot.reference_configuration())
        except BaseException:
            self.close()
            raise
        if open:
            self._vis.open()

    # ------------------------------------------------------------------ lifetime
    @staticmethod
    def _cleanup(vis: meshcat.Visualizer, server: ServerProcess | None) -> None:
        vis.window.zmq_socket.close(linger=0)
        if server is not None:
            server.close()

    def close(self) -> None:
        """Disconnect; stop the server if this viewer started it. Safe to call twice."""
        self._finalizer()

    @property
    def closed(self) -> bool:
        return not self._finalizer.alive

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self.closed else self.url
        return f"Viewer('{self.robot.name}', {state})"

    # ------------------------------------------------------------------ addresses
    @property
    def url(self) -> str:
        """The web page of the scene, ``http://127.0.0.1:PORT/static/``."""
        return self._vis.url()

    @property
    def zmq_url(self) -> str:
        """The ZeroMQ URL of the server (pass it to another :class:`Viewer` to share the scene)."""
        return self._zmq_url

    @property
    def server_pid(self) -> int | None:
        """Process id of the server this viewer started, ``None`` if it connected to one."""
        return None if self._server is None else self._server.process.pid

    # ------------------------------------------------------------------ drawing
    def _check_open(self) -> None:
        if self.closed:
            raise ViewerError("this Viewer is closed; create a new one")

    def _configuration(self, q: object, name: str) -> np.ndarray:
        arr = np.asarray(q, dtype=float)
        if arr.shape == (self.robot.nq,):
            return self.robot.check_q(arr, name)
        if arr.shape == (self.robot.nv,):
            return self.robot.to_configuration(arr)
        raise ShapeError(
            f"{name}: expected a configuration of shape ({self.robot.nq},) or joint coordinates of shape "
            f"({self.robot.nv},) for robot '{self.robot.name}', got shape {arr.shape}"
        )

    def _ghost(self) -> Layer:
        if self._ghost_layer is None:
            self._ghost_layer = Layer(self._vis, self.robot, moving_geometry(self._geom), GHOST_NODE, ghost=True)
        return self._ghost_layer

    def _show_ghost(self, visible: bool) -> None:
        if visible:
            self._ghost().node.set_property("visible", True)
        elif self._ghost_layer is not None:
            self._ghost_layer.node.set_property("visible", False)

    def _set_camera(self) -> None:
        """Look at the base from the +x side, slightly above, at 1.7 times the robot's reach
        (the largest distance of a geometry placement from the origin at the reference
        configuration, m; meshcat's orbit controls turn about the world origin)."""
        poses = self._robot_layer.poses(self.robot.reference_configuration())
        reach = max([0.5] + [float(np.linalg.norm(p[:3, 3])) for p in poses]) + 0.2
        direction = np.array([1.0, 0.35, 0.45]) / np.linalg.norm([1.0, 0.35, 0.45])
        x, y, z = 1.7 * reach * direction
        # the camera's own frame is the world frame rotated by +90° about x: (x, z, −y)
        self._vis["/Cameras/default/rotated/<object>"].set_property("position", [x, z, -y])

    def show(self, q: object, *, q_ref: object = None) -> None:
        """Place the robot at ``q`` and, if ``q_ref`` is given, the ghost at ``q_ref``.

        Each is a configuration ``(nq,)`` or joint coordinates ``(nv,)`` (rad, m).
        """
        self._check_open()
        self._robot_layer.display(self._configuration(q, "q"))
        self._show_ghost(q_ref is not None)
        if q_ref is not None:
            self._ghost().display(self._configuration(q_ref, "q_ref"))

    def set_visible(self, *, robot: bool | None = None, ghost: bool | None = None) -> None:
        """Show or hide the actual robot and the ghost (``None`` leaves one as it is)."""
        self._check_open()
        if robot is not None:
            self._robot_layer.node.set_property("visible", bool(robot))
        if ghost is not None:
            self._show_ghost(bool(ghost))

    def replay(self, result: SimulationResult, *, ghost: bool = True, fps: float = 30, loop: bool = True) -> int:
        """Send ``result`` as an animation that the browser plays in real time.

        The actual robot follows q(t) (``result.q``), the ghost (if ``ghost``) the desired
        q_d(t) (``result.q_ref``), both in joint coordinates ``(T, nv)`` converted with
        :meth:`Robot.to_configuration`. Frames are taken every 1/``fps`` s of simulated time,
        t_k = t_0 + k/fps up to ``result.t[-1]``; at each, every moving geometry g gets its
        world placement ⁰M_g = ⁰M_i(q(t_k)) · ⁱM_g (forward kinematics of its parent joint i
        times the URDF's visual origin; metres, unit quaternion). ``loop`` repeats the replay
        forever.

        Returns:
            The number of animation frames sent.
        """
        self._check_open()
        t, q, q_ref = _check_result(self.robot, result)
        try:
            rate = float(fps)
        except (TypeError, ValueError):
            rate = math.nan
        if isinstance(fps, bool) or not (math.isfinite(rate) and rate > 0):
            raise ConfigError(f"fps must be a positive number of frames per second, got {fps!r}")
        fps = rate
        n_frames = math.floor((t[-1] - t[0]) * fps + 1e-9) + 1
        ts = t[0] + np.arange(n_frames) / fps
        layers = [(self._robot_layer, interp_rows(t, q, ts))]
        self._show_ghost(ghost)
        if ghost:
            layers.append((self._ghost(), interp_rows(t, q_ref, ts)))
        anim = Animation(default_framerate=fps)
        for layer, thetas in layers:
            layer.display(self.robot.to_configuration(thetas[0]))  # static pose (and mesh scale) at t0
            for k, theta in enumerate(thetas):
                poses = layer.poses(self.robot.to_configuration(theta))
                with anim.at_frame(self._vis, k) as frame:
                    for path, pose, moving in zip(layer.paths, poses, layer.moving, strict=True):
                        if moving:
                            frame[path].set_transform(pose)
        self._vis.set_animation(anim, play=True, repetitions=math.inf if loop else 1)
        return n_frames

    # ------------------------------------------------------------------ HTML
    def static_html(self) -> str:
        """The scene as one standalone HTML document (meshcat's JavaScript, the geometry and any
        animation embedded; it needs no server and no network)."""
        self._check_open()
        return self._vis.static_html()

    def jupyter_cell(self, height: int = 400) -> HTML:
        """A live view for a notebook cell: an iframe on :attr:`url` (the notebook's browser
        must reach 127.0.0.1 on this machine)."""
        self._check_open()
        return self._vis.jupyter_cell(height=height)

    def render(self, height: int = 400) -> HTML:
        """A snapshot of the scene for a notebook cell, embedded in the notebook (an iframe
        with the :meth:`static_html` document as ``srcdoc``; works when the server is not
        reachable from the notebook's browser, and in exported notebooks)."""
        return _iframe(self.static_html(), height)


def _check_result(robot: Robot, result: SimulationResult) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if not isinstance(result, SimulationResult):
        raise ConfigError(f"expected a SimulationResult (from armtrack.simulate), got {type(result).__name__}")
    if tuple(result.joint_names) != robot.joint_names:
        raise ConfigError(
            f"the result was computed for joints {list(result.joint_names)}, but the viewer shows robot "
            f"'{robot.name}' with joints {list(robot.joint_names)}; replay it with the robot it was simulated on"
        )
    t = np.asarray(result.t, dtype=float)
    if t.ndim != 1 or t.size == 0 or result.q.shape != (t.size, robot.nv) or result.q_ref.shape != result.q.shape:
        raise ShapeError(
            f"result: expected t (T,) with T >= 1 and q, q_ref (T, {robot.nv}); got t {t.shape}, "
            f"q {result.q.shape}, q_ref {result.q_ref.shape}"
        )
    return t, np.asarray(result.q), np.asarray(result.q_ref)


def _iframe(document: str, height: int) -> HTML:
    srcdoc = document.replace("&", "&amp;").replace('"', "&quot;")
    return HTML(
        f'<div style="height: {int(height)}px; width: 100%; overflow: hidden; resize: both">'
        f'<iframe srcdoc="{srcdoc}" style="width: 100%; height: 100%; border: none"></iframe></div>'
    )


def serve_replay(
    robot: Robot,
    result: SimulationResult,
    *,
    ghost: bool = True,
    fps: float = 30,
    open: bool = False,
    stream: TextIO | None = None,
) -> None:
    """Start a viewer on 127.0.0.1, send the replay of ``result``, print the URL to open (on
    ``stream``, default stdout) and serve until interrupted (Ctrl-C). The server stops when
    this returns.

    Raises:
        ViewerError: the server stopped on its own.
    """
    stream = stream if stream is not None else sys.stdout
    with Viewer(robot, open=open) as viewer:
        viewer.replay(result, ghost=ghost, fps=fps)
        if viewer._server is None:  # Viewer() without zmq_url starts its own server
            raise ViewerError("serve_replay: the viewer has no server of its own to wait on")
        server = viewer._server.process
        try:  # entered before the URL is printed, so a Ctrl-C right after it is still a clean stop
            print(f"meshcat replay of '{robot.name}' at {viewer.url}  (Ctrl-C to stop)", file=stream, flush=True)
            while server.poll() is None:
                time.sleep(0.5)
        except KeyboardInterrupt:
            return
        raise ViewerError(f"the meshcat server stopped (exit code {server.returncode}); the replay is no longer served")


def html_string(robot: Robot, result: SimulationResult, *, ghost: bool = True, fps: float = 30) -> str:
    """The animated replay of ``result`` as one standalone, offline HTML document (a string).

    A private meshcat server on 127.0.0.1 builds the scene and is stopped before returning.
    """
    with Viewer(robot) as viewer:
        viewer.replay(result, ghost=ghost, fps=fps)
        return viewer.static_html()


def replay_cell(
    robot: Robot, result: SimulationResult, *, ghost: bool = True, fps: float = 30, height: int = 400
) -> HTML:
    """The animated replay embedded in a notebook cell (no server needs to stay up)."""
    return _iframe(html_string(robot, result, ghost=ghost, fps=fps), height)


def check_html_path(path: str | Path, *, overwrite: bool = False) -> Path:
    """``path`` as a :class:`~pathlib.Path` if :func:`export_html` may write it.

    Raises:
        ConfigError: ``path`` is a folder, or its folder does not exist.
        OverwriteError: ``path`` exists and ``overwrite`` is false.
    """
    path = Path(path)
    if path.is_dir():
        raise ConfigError(
            f"cannot write the HTML replay to {path}: it is a folder; give a file name, e.g. {path / 'replay.html'}"
        )
    if path.exists() and not overwrite:
        raise OverwriteError(f"{path} already exists; pass overwrite=True (CLI: --force) to replace it")
    if not path.parent.is_dir():
        raise ConfigError(f"cannot write {path}: the folder {path.parent} does not exist; create it first")
    return path


def export_html(
    robot: Robot,
    result: SimulationResult,
    path: str | Path,
    *,
    ghost: bool = True,
    fps: float = 30,
    overwrite: bool = False,
) -> Path:
    """Write the animated replay of ``result`` to ``path``: one HTML file that opens offline
    in any browser with WebGL (meshcat's JavaScript and the robot's meshes are embedded).

    Raises:
        OverwriteError: ``path`` exists and ``overwrite`` is false, or is a symbolic link.
    """
    from armtrack.io.outputs import atomic_file

    path = check_html_path(path, overwrite=overwrite)
    document = html_string(robot, result, ghost=ghost, fps=fps)
    with atomic_file(path, overwrite=overwrite, mode="w") as fh:  # never through a link, never truncated
        fh.write(document)
    return path


__all__ = [
    "GHOST_COLOR",
    "GHOST_NODE",
    "GHOST_OPACITY",
    "ROBOT_NODE",
    "Viewer",
    "check_html_path",
    "export_html",
    "html_string",
    "replay_cell",
    "serve_replay",
]
