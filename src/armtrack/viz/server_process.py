"""The meshcat server process a :class:`~armtrack.viz.Viewer` starts
(``python -m armtrack.viz.server``), on the loopback interface only: its ``zmq_url`` checked,
its two addresses read from its output, and its stop.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
from typing import IO
from urllib.parse import urlsplit

from armtrack.errors import ConfigError, ViewerError

#: the only interface the server listens on
LOOPBACK = "127.0.0.1"
#: hosts accepted in a ``zmq_url`` (the loopback interface)
LOOPBACK_HOSTS = (LOOPBACK, "localhost", "::1")


def check_zmq_url(zmq_url: str) -> tuple[str, int]:
    parts = urlsplit(zmq_url)
    try:
        port = parts.port
    except ValueError:
        port = None
    if parts.scheme != "tcp" or parts.hostname not in LOOPBACK_HOSTS or port is None:
        raise ConfigError(
            f"zmq_url {zmq_url!r}: the viewer talks only to a meshcat server on this machine's loopback "
            f"interface; give tcp://127.0.0.1:PORT, or zmq_url=None to start a server"
        )
    return parts.hostname, port


class ServerProcess:
    """A meshcat server subprocess (``python -m armtrack.viz.server``) on 127.0.0.1."""

    def __init__(self, zmq_url: str | None = None) -> None:
        args = [] if zmq_url is None else ["--zmq-url", zmq_url]
        self._stderr = tempfile.TemporaryFile()  # noqa: SIM115 - closed in close()
        self.process = subprocess.Popen(
            [sys.executable, "-u", "-m", "armtrack.viz.server", *args],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=self._stderr,
        )
        self._stdout: IO[bytes] = self.process.stdout  # type: ignore[assignment]  # stdout=PIPE: never None
        self.zmq_url = self._read_line("zmq_url=")
        self.web_url = self._read_line("web_url=")
        self._stdout.close()

    def _read_line(self, key: str) -> str:
        line = b"-"
        while line:  # readline returns b"" once the server has exited and its output is read
            line = self._stdout.readline()
            text = line.decode("utf-8", "replace").strip()
            if text.startswith(key):
                return text[len(key) :]
        self.process.wait()
        self._stderr.seek(0)
        err = self._stderr.read().decode("utf-8", "replace").strip().splitlines()
        self.close()
        raise ViewerError(
            f"the meshcat server exited with code {self.process.returncode} before it was ready"
            + (f" ({err[-1]})" if err else "")
            + "; check that some ports from 6000 (ZeroMQ) and 7000 (web) up are free on 127.0.0.1"
        )

    def close(self) -> None:
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:  # pragma: no cover - the server stops on SIGTERM
                self.process.kill()
                self.process.wait()
        self._stderr.close()
