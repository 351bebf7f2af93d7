"""A meshcat server that listens on the loopback interface only.

meshcat's own server (``meshcat.servers.zmqserver``) binds its ZeroMQ socket to
``tcp://127.0.0.1`` but starts its web server with ``Application.listen(port)``, which binds
every interface (``0.0.0.0`` and ``::``), so anyone on the network could watch the scene.
:class:`LoopbackBridge` is the same bridge with both sockets on 127.0.0.1.

Run as ``python -m armtrack.viz.server [--zmq-url tcp://127.0.0.1:PORT]``: the process
prints ``zmq_url=...`` and ``web_url=...`` on two lines of stdout, then serves until it is
terminated or its parent process exits.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys

import tornado.ioloop
import tornado.web
from meshcat.servers.zmqserver import (
    VIEWER_HTML,
    VIEWER_ROOT,
    StaticFileHandlerNoCache,
    WebSocketHandler,
    ZMQWebSocketBridge,
)

from armtrack.errors import ConfigError
from armtrack.viz.server_process import LOOPBACK, check_zmq_url


class _LoopbackApplication(tornado.web.Application):
    """A tornado application whose ``listen`` binds 127.0.0.1 whatever address it is given."""

    def listen(self, port: int, address: str | None = None, **kwargs):
        return super().listen(port, address=LOOPBACK, **kwargs)


class LoopbackBridge(ZMQWebSocketBridge):
    """meshcat's ZeroMQ ↔ WebSocket bridge, with both sockets on the loopback interface only.

    The web server binds 127.0.0.1 whatever ``host`` is given; a ``zmq_url`` that is not
    ``tcp://127.0.0.1:PORT`` (or ``localhost``, ``[::1]``) is refused with
    :class:`~armtrack.errors.ConfigError` before anything is bound.
    """

    def __init__(self, zmq_url: str | None = None, host: str = LOOPBACK, **kwargs) -> None:
        if zmq_url is not None:
            check_zmq_url(zmq_url)
        super().__init__(zmq_url=zmq_url, host=LOOPBACK, **kwargs)

    def setup_zmq(self, url: str):
        check_zmq_url(url)
        return super().setup_zmq(url)

    def make_app(self) -> tornado.web.Application:
        return _LoopbackApplication(
            [
                (r"/static/(.*)", StaticFileHandlerNoCache, {"path": VIEWER_ROOT, "default_filename": VIEWER_HTML}),
                (r"/", WebSocketHandler, {"bridge": self}),
            ]
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="meshcat server on 127.0.0.1 (armtrack)")
    parser.add_argument("--zmq-url", default=None, help="ZeroMQ URL to bind, e.g. tcp://127.0.0.1:6000")
    args = parser.parse_args(argv)
    try:
        bridge = LoopbackBridge(zmq_url=args.zmq_url)
    except ConfigError as exc:
        parser.error(f"{exc} (this server listens on 127.0.0.1 only)")
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    # nobody reads stdout from now on: send it to /dev/null so that a full pipe never blocks
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    parent = os.getppid()

    def stop_when_orphaned() -> None:
        if os.getppid() != parent:
            tornado.ioloop.IOLoop.current().stop()

    tornado.ioloop.PeriodicCallback(stop_when_orphaned, 1000).start()
    with contextlib.suppress(KeyboardInterrupt):
        bridge.run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
