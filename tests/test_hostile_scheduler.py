"""``armtrack sweep --executor dask --scheduler ADDRESS`` at addresses where no Dask scheduler
answers (issue 22, class 9): an empty address, an unknown protocol, a bad port, a port where
nothing listens, a port that accepts and stays silent, an HTTP server.

Each is refused with armtrack's error naming the address and the fix, before ``study.json`` or
``parts/`` exist (the rerun with a good address needs no ``--force``), and without the
``distributed`` client ever reading the port (which would take an HTTP reply's first 8 bytes
for a length and try to allocate exabytes). The silent ports are given the stated connect
timeout (:data:`~armtrack.simulation.scheduler.CONNECT_TIMEOUT`), no more.
"""

from __future__ import annotations

import contextlib
import http.server
import socket
import threading
from pathlib import Path

import pytest

from armtrack.cli import main
from armtrack.simulation.scheduler import CONNECT_TIMEOUT

EXPERIMENT = """\
[robot]
example = "paper_arm"
[trajectory]
family = "paper1"
[simulation]
t_final = 0.2
settle_time = 0.1
"""
STUDY = 'base = "exp.toml"\n[sweep]\nchunk = 1\n[sweep.axes]\n"gains.K1" = [20, 30]\n'


@contextlib.contextmanager
def _silent_port():
    """A port that accepts connections and never sends a byte."""
    server = socket.create_server(("127.0.0.1", 0))
    accepted: list[socket.socket] = []

    def accept() -> None:
        with contextlib.suppress(OSError):
            accepted.append(server.accept()[0])

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    try:
        yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    finally:
        server.close()
        for conn in accepted:
            conn.close()


@contextlib.contextmanager
def _http_port():
    """A real HTTP server (as a Dask dashboard is one)."""
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"tcp://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


def _closed_port() -> str:
    with socket.create_server(("127.0.0.1", 0)) as s:
        port = s.getsockname()[1]
    return f"tcp://127.0.0.1:{port}"  # closed again: nothing listens there


@contextlib.contextmanager
def _given(address: str):
    yield address


ADDRESSES = {
    "empty": (lambda: _given(""), r"--scheduler: got ''; give the address of a running scheduler, tcp://HOST:PORT"),
    "blank": (lambda: _given("   "), r"--scheduler: got '   '; give the address"),
    "foo://": (lambda: _given("foo://127.0.0.1:8786"), r"unknown protocol 'foo://'; armtrack connects with tcp://"),
    "no host": (lambda: _given("tcp://:8786"), r"no host in the address; give tcp://HOST:PORT"),
    "port 70000": (lambda: _given("tcp://127.0.0.1:70000"), r"port '70000' is not a number from 1 to 65535"),
    "port abc": (lambda: _given("tcp://127.0.0.1:abc"), r"port 'abc' is not a number from 1 to 65535"),
    "nothing listens": (lambda: _given(_closed_port()), r"nothing listens on that port; start one with `dask"),
    "a silent port": (
        _silent_port,
        rf"accepted the connection but sent nothing Dask sends within {CONNECT_TIMEOUT:g} s",
    ),
    "an HTTP server": (_http_port, rf"(sent nothing Dask sends within {CONNECT_TIMEOUT:g} s|not Dask's protocol)"),
}


@pytest.mark.parametrize("case", list(ADDRESSES))
def test_a_scheduler_that_is_not_there_is_refused_before_any_file(tmp_path, snapshot, capsys, case):
    pytest.importorskip("distributed")
    (tmp_path / "exp.toml").write_text(EXPERIMENT)
    (tmp_path / "study.toml").write_text(STUDY)
    out = tmp_path / "out"
    make, message = ADDRESSES[case]
    before = snapshot(tmp_path)
    with make() as address:
        argv = ["sweep", str(tmp_path / "study.toml"), "--out", str(out), "--executor", "dask", "--scheduler", address]
        code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert "armtrack sweep:" in err and "Traceback" not in err, err
    assert any(__import__("re").search(message, line) for line in err.splitlines()), err
    assert snapshot(tmp_path) == before  # no study.json, no parts/, not even the folder
    assert not out.exists()


def test_a_local_dask_run_ends_without_a_traceback(tmp_path, capfd):
    """The heartbeat error a worker logged when its scheduler closed first (class 12) is gone."""
    pytest.importorskip("distributed")
    (tmp_path / "exp.toml").write_text(EXPERIMENT)
    (tmp_path / "study.toml").write_text(STUDY)
    code = main(["sweep", str(tmp_path / "study.toml"), "--out", str(tmp_path / "out"), "--executor", "dask",
                 "--workers", "2"])  # fmt: skip
    captured = capfd.readouterr()
    assert code == 0, captured.err
    assert "Traceback" not in captured.err and "heartbeat" not in captured.err.lower(), captured.err
    assert (Path(tmp_path) / "out" / "study.json").is_file()
