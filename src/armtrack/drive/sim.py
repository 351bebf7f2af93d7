"""An embedded franky-sim server: a simulated FR3 that speaks the robot's network protocol.

franky-sim (MuJoCo physics) answers on TCP port 1337 (robot) and 1338 (gripper) of the
address it binds. Left to itself it takes the first free address of 127.0.0.0/8; here it is
given only loopback candidates, 127.0.0.1 first, and the address it bound is checked to be
loopback before anything connects. When a client connects, franky-sim 1.0.4 opens its UDP
state socket on 0.0.0.0 (every interface); in the child that socket is bound to the server's
loopback address instead (:class:`_LoopbackSocket`), so nothing listens beyond loopback.

The server runs in a child process (its physics loop is Python and would otherwise compete
for the interpreter lock with the torque loop's callback, as a real robot never does). The
child ignores Ctrl-C, so that the drive can still stop the arm gracefully, and exits when
:meth:`EmbeddedSim.close` asks it to or when its parent disappears.

Two clocks (``clock=``):

* ``"lockstep"`` (default): while a motion runs, each 1 ms physics step waits for the
  client's command in reply to the state it was sent, then steps, and never runs faster than
  1 ms of wall clock per step. On a quiet computer this is the robot's 1 kHz; on a busy one
  the simulated arm slows down with the client, and no sample is ever missed, skipped or late
  in the robot's time. If the client stays silent for :data:`STALL` s (less than libfranka's
  own 1 s wait for a state) the simulator steps on at 1 kHz of wall clock until it answers
  again (a client that hung is then ended by franky's own watchdog, as on a robot).
* ``"realtime"``: franky-sim's own loop. Each step (commands read, one 1 ms MuJoCo step, the
  state sent) is followed by a sleep to 1 ms of wall clock; the simulator never catches up a
  late step, so its clock runs at most at wall-clock speed. A command that arrives late is not
  waited for: the previous torque is held for that step. libfranka keeps only the newest state
  when several are waiting, so a client that falls behind skips samples (time steps of 2 ms
  or more), and franky's ``SimpleTorqueMotion`` ends the motion with a
  ``TorqueSignalTimeoutException`` when no new torque has been published for 50 ms of the
  robot's time. On a loaded computer any of these can happen; the outcome is then not a
  property of the experiment.
"""

from __future__ import annotations

import contextlib
import ipaddress
import json
import os
import select
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any, cast

from armtrack.errors import ArmtrackError, ConfigError

#: candidate addresses, all loopback: 127.0.0.1, then 127.0.0.2 … (when a port is taken)
LOOPBACK_CANDIDATES = tuple(f"127.0.0.{i}" for i in range(1, 33))
#: seconds to wait for the child to build MuJoCo's model and bind, and for its answer to a
#: query: limits for a child that hangs, not for a slow one (a busy machine took 30–130 s to
#: start it; a child that ends is noticed at once)
START_TIMEOUT = 600.0
ANSWER_TIMEOUT = 120.0
#: the simulator's clocks (see the module docstring)
CLOCKS = ("lockstep", "realtime")
#: lockstep: the simulator's step (s), and the wall time it waits for a client's command (s); the
#: client's own wait for a state (libfranka's receive timeout) is 1 s, so STALL stays below it
TICK = 1e-3
STALL = 0.5


class SimulatorUnavailableError(ArmtrackError, RuntimeError):
    """franky-sim (or its MuJoCo) is missing or could not start."""


def _loopback_only(module, host: str) -> list:  # pragma: no cover - runs in the child process
    """Make ``module``'s sockets bind ``host`` where they would bind every interface; returns
    the list to which every datagram (UDP) socket it binds is appended."""
    import socket
    import types

    datagrams: list = []

    class _LoopbackSocket(socket.socket):
        def bind(self, address):
            if isinstance(address, tuple) and address[0] in ("", "0.0.0.0"):
                address = (host, *address[1:])
            super().bind(address)
            if self.type == socket.SOCK_DGRAM:
                datagrams.append(self)

    module.socket = types.SimpleNamespace(**{**vars(socket), "socket": _LoopbackSocket})
    return datagrams


def _lockstep(server, datagrams: list) -> None:  # pragma: no cover - runs in the child process
    """The ``"lockstep"`` clock: while a motion runs and its client answers each state with a
    command, wait (up to :data:`STALL` s) for that command before the next step; at most one
    step per :data:`TICK` of wall clock. Until the first command of a motion (libfranka reads
    states without answering while it starts one), and after a stall, step every TICK until
    the client answers."""
    import threading

    robot_server = server.robot_servers[0]

    def loop() -> None:
        answering, motion = False, 0
        while server.running:
            start = time.monotonic()
            sock = datagrams[-1] if datagrams else None
            if robot_server.current_motion_id and sock is not None and sock.fileno() >= 0:
                answering = answering and robot_server.current_motion_id == motion
                answering = bool(select.select([sock], [], [], STALL if answering else TICK)[0])
            else:
                answering = False
            motion = robot_server.current_motion_id
            server.run_once(realtime=False)
            time.sleep(max(0.0, TICK - (time.monotonic() - start)))

    server.running = True
    server.async_thread = threading.Thread(target=loop, daemon=True)
    server.async_thread.start()


PREFIX = "armtrack-sim "


def _send(message: object) -> None:  # pragma: no cover - runs in the child process
    print(PREFIX + json.dumps(message), flush=True)


def _serve(initial_q, candidates, clock) -> None:  # pragma: no cover - runs in the child process
    """The child: start the server, say ``ready HOST``, then answer ``q`` and stop on ``stop``/EOF."""
    import logging
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        import franky_sim
        from franky_sim import franka_server
        from franky_sim.mujoco_simulator import MujocoSimulator
    except ImportError as exc:
        _send(["error", f"--franka-sim needs franky-sim and mujoco ({exc}); pip install 'armtrack[franka-sim]'"])
        return
    logging.getLogger("franky_sim").setLevel(logging.ERROR)
    sim = MujocoSimulator()
    sim.init()
    arm = sim.add_robot(**({} if initial_q is None else {"initial_q": tuple(initial_q)}))
    server = franky_sim.SimulationServer(sim, hostname_candidates=list(candidates))
    try:
        server.init()
    except Exception as exc:
        _send(["error", f"franky-sim could not bind {candidates[0]} … {candidates[-1]} (ports 1337/1338): {exc}"])
        sim.cleanup()
        return
    datagrams = _loopback_only(franka_server, arm.hostname)
    if clock == "lockstep":
        _lockstep(server, datagrams)
    else:
        server.run_async()
    _send(["ready", arm.hostname])
    try:
        for line in sys.stdin:  # ends when the parent closes the pipe or disappears
            if line.strip() == "q":
                _send(["q", list(arm.inner_state.q)])
            else:
                break
    finally:
        server.cleanup()
        sim.cleanup()


class EmbeddedSim:
    """A franky-sim server on loopback in a child process; use as a context manager.

    Args:
        initial_q: the simulated arm's posture at start ``(7,)`` (rad); default franky-sim's.
        candidates: addresses to try, each must be loopback.
        clock: ``"lockstep"`` (each step waits for the client's command; no sample missed on
            a busy computer) or ``"realtime"`` (franky-sim's wall-clock loop); see the module.

    Attributes:
        host: the address the server bound (connect ``franky.Robot(host)`` to it).
    """

    def __init__(
        self,
        initial_q: Sequence[float] | None = None,
        candidates: Sequence[str] = LOOPBACK_CANDIDATES,
        clock: str = "lockstep",
    ):
        if clock not in CLOCKS:
            raise ConfigError(f"the embedded simulator's clock is one of {', '.join(CLOCKS)}; got {clock!r}")
        self.clock = clock
        for c in candidates:
            if not ipaddress.ip_address(c).is_loopback:
                raise ConfigError(f"the embedded simulator binds loopback addresses only; {c!r} is not one")
        args = json.dumps({"initial_q": None if initial_q is None else [float(x) for x in initial_q],
                           "candidates": list(candidates), "clock": clock})  # fmt: skip
        src = str(Path(__file__).resolve().parents[2])
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [src, os.environ.get("PYTHONPATH")]))}
        self._proc = subprocess.Popen(
            [sys.executable, "-m", "armtrack.drive.sim", args],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True, env=env,
        )  # fmt: skip
        # both pipes exist: they were asked for (subprocess.PIPE); typed here once
        self._stdin, self._stdout = cast(IO[str], self._proc.stdin), cast(IO[str], self._proc.stdout)
        self._closed = False
        kind, value = self._receive(START_TIMEOUT)
        if kind != "ready":
            self.close()
            raise SimulatorUnavailableError(value)
        self.host: str = value
        if not ipaddress.ip_address(self.host).is_loopback:  # pragma: no cover - guarded by the candidates
            self.close()
            raise SimulatorUnavailableError(f"franky-sim bound {self.host}, which is not loopback; stopped it")

    def _receive(self, timeout: float) -> tuple[str, Any]:
        """The child's next protocol message (other output, e.g. MuJoCo's, is skipped)."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0 or not select.select([self._stdout], [], [], left)[0]:
                return "error", f"franky-sim did not answer within {timeout:g} s"
            line = self._stdout.readline()
            if not line:
                return "error", f"franky-sim's process ended (exit status {self._proc.wait()})"
            if line.startswith(PREFIX):
                kind, value = json.loads(line[len(PREFIX) :])
                return kind, value

    @property
    def pid(self) -> int:
        """The server process's id."""
        return self._proc.pid

    @property
    def joint_positions(self) -> tuple[float, ...]:
        """The simulated arm's joint angles now (rad), read from the physics."""
        self._stdin.write("q\n")
        self._stdin.flush()
        kind, value = self._receive(ANSWER_TIMEOUT)
        if kind != "q":
            raise SimulatorUnavailableError(value)
        return tuple(value)

    def close(self) -> None:
        """Stop the server process (idempotent): sockets closed, physics stopped."""
        if self._closed:
            return
        self._closed = True
        with contextlib.suppress(OSError, ValueError):
            self._stdin.write("stop\n")
            self._stdin.close()
        try:
            self._proc.wait(timeout=ANSWER_TIMEOUT)
        except subprocess.TimeoutExpired:
            self._proc.terminate()
            self._proc.wait(timeout=5.0)
        with contextlib.suppress(OSError, ValueError):
            self._stdout.close()

    def __enter__(self) -> EmbeddedSim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


if __name__ == "__main__":  # pragma: no cover - the child process
    _opts = json.loads(sys.argv[1])
    _serve(_opts["initial_q"], _opts["candidates"], _opts.get("clock", "lockstep"))
