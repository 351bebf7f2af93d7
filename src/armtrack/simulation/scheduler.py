"""The address of a running Dask scheduler (``--scheduler``), checked before any work.

:func:`check_scheduler` reads the address and asks the machine there, within
:data:`CONNECT_TIMEOUT` seconds, whether it is a Dask scheduler: it opens a TCP connection and
waits for the greeting a scheduler sends every client at once (``distributed``'s handshake: an
8-byte little-endian length, then that many bytes of frames, the first 8 of which count the
frames). It refuses, naming the address and the fix:

* an empty address, or a protocol other than ``tcp://`` and ``tls://`` (``foo://…``);
* a host that does not resolve, a port outside 1…65535;
* a port where nothing listens, or no answer to the connection within the timeout;
* a port that accepts but stays silent for the timeout (``distributed`` would wait far longer);
* a port that answers something else, e.g. an HTTP server (the dashboard, 8787): ``distributed``
  would read its first 8 bytes as a length and try to allocate exabytes.

``tls://`` connections are checked up to the TCP connection (the greeting is encrypted).
"""

from __future__ import annotations

import socket
import time

from armtrack.errors import ConfigError

#: seconds a scheduler has to accept a connection, and then to greet
CONNECT_TIMEOUT = 3.0
#: the protocols of distributed's comms that reach another machine and that armtrack checks
PROTOCOLS = ("tcp", "tls")
#: Dask's default scheduler port
DEFAULT_PORT = 8786
#: the largest greeting a scheduler sends (bytes); its handshake is about a hundred
MAX_GREETING = 2**16
_FIX = "start one with `dask scheduler` (it prints its tcp://HOST:PORT) and `dask worker ADDRESS`, or use --workers N"


def check_scheduler(address: object, timeout: float = CONNECT_TIMEOUT) -> str:
    """``address`` as ``protocol://host:port`` if a Dask scheduler answers there.

    Raises:
        ConfigError: naming what was given, what was found there and the fix.
    """
    if not isinstance(address, str) or not address.strip():
        raise ConfigError(f"--scheduler: got {address!r}; give the address of a running scheduler, tcp://HOST:PORT")
    text = address.strip()
    protocol, sep, rest = text.partition("://")
    if not sep:
        protocol, rest = "tcp", text
    if protocol not in PROTOCOLS:
        raise ConfigError(
            f"--scheduler {text}: unknown protocol '{protocol}://'; armtrack connects with "
            f"{' or '.join(p + '://' for p in PROTOCOLS)} (e.g. tcp://10.0.0.5:{DEFAULT_PORT})"
        )
    host, port = _host_port(text, rest)
    shown = f"{protocol}://{f'[{host}]' if ':' in host else host}:{port}"
    sock = _connect(shown, host, port, timeout)
    with sock:
        if protocol == "tcp":
            _greeting(shown, sock, timeout)
    return shown


def _host_port(text: str, rest: str) -> tuple[str, int]:
    rest = rest.rstrip("/")
    if rest.startswith("["):  # [v6 address]:port
        host, _, tail = rest[1:].partition("]")
        port_text = tail[1:] if tail.startswith(":") else ""
    elif rest.count(":") == 1:
        host, port_text = rest.split(":")
    else:
        host, port_text = rest, ""
    if not host or "/" in host:
        raise ConfigError(f"--scheduler {text}: no host in the address; give tcp://HOST:PORT")
    if not port_text:
        return host, DEFAULT_PORT
    if not port_text.isdigit() or not 0 < int(port_text) < 65536:
        raise ConfigError(f"--scheduler {text}: port {port_text!r} is not a number from 1 to 65535")
    return host, int(port_text)


def _connect(shown: str, host: str, port: int, timeout: float) -> socket.socket:
    try:
        return socket.create_connection((host, port), timeout=timeout)
    except socket.gaierror as exc:
        raise ConfigError(f"--scheduler {shown}: the host '{host}' is unknown ({exc.strerror}); {_FIX}") from None
    except TimeoutError:
        raise ConfigError(
            f"--scheduler {shown}: no answer to the connection within {timeout:g} s (no such machine, or a "
            f"firewall); {_FIX}"
        ) from None
    except ConnectionRefusedError:
        raise ConfigError(f"--scheduler {shown}: nothing listens on that port; {_FIX}") from None
    except OSError as exc:
        raise ConfigError(f"--scheduler {shown}: cannot connect ({exc.strerror or exc}); {_FIX}") from None


def _greeting(shown: str, sock: socket.socket, timeout: float) -> None:
    """Read the scheduler's handshake (see the module docstring) or refuse."""
    deadline = time.monotonic() + timeout
    head = _read(sock, 8, deadline, shown, timeout)
    size = int.from_bytes(head, "little")
    if not 16 <= size <= MAX_GREETING:
        raise ConfigError(
            f"--scheduler {shown}: the port answered {head!r}…, not Dask's protocol (is it the dashboard or another "
            f"HTTP server? a scheduler listens on {DEFAULT_PORT} unless told otherwise); {_FIX}"
        )
    body = _read(sock, size, deadline, shown, timeout)
    frames = int.from_bytes(body[:8], "little")
    if not 1 <= frames <= 64 or 8 * (1 + frames) > size:
        raise ConfigError(f"--scheduler {shown}: the port's greeting is not Dask's ({body[:16]!r}…); {_FIX}")


def _read(sock: socket.socket, n: int, deadline: float, shown: str, timeout: float) -> bytes:
    data = b""
    while len(data) < n:
        left = deadline - time.monotonic()
        try:
            if left <= 0:
                raise TimeoutError
            sock.settimeout(left)
            chunk = sock.recv(n - len(data))
        except TimeoutError:
            raise ConfigError(
                f"--scheduler {shown}: the port accepted the connection but sent nothing Dask sends within "
                f"{timeout:g} s (a scheduler greets every client at once): is it the right port? {_FIX}"
            ) from None
        except OSError as exc:
            raise ConfigError(f"--scheduler {shown}: the connection failed ({exc.strerror or exc}); {_FIX}") from None
        if not chunk:
            raise ConfigError(f"--scheduler {shown}: the port closed the connection without a greeting; {_FIX}")
        data += chunk
    return data


__all__ = ["CONNECT_TIMEOUT", "DEFAULT_PORT", "PROTOCOLS", "check_scheduler"]
