"""Opening serial ports: every port goes through pyserial's ``serial_for_url``; plus a TCP server end.

Portable (no POSIX-only imports): a firmware engineer on any OS imports the codec, the host
link and this module. The pseudo-terminal pair lives in :mod:`.ptyport` (POSIX only).
"""

from __future__ import annotations

import select
import socket
from typing import Any

import serial

#: Lets ``serial_for_url("vline://NAME?end=a")`` find firmware_link/protocol_vline.py.
_HANDLER_PACKAGE = "wheelintent.firmware_link"


def register_vline_handler() -> None:
    """Let pyserial open ``vline://`` URLs (the in-process fault-injecting line); done on first use, not at import."""
    if _HANDLER_PACKAGE not in serial.protocol_handler_packages:
        serial.protocol_handler_packages.append(_HANDLER_PACKAGE)


DEFAULT_BAUDRATE = 115200


def open_port(url: str, *, timeout: float | None = 0.01, baudrate: int = DEFAULT_BAUDRATE) -> Any:
    """Open ``url`` (``loop://``, ``socket://host:port``, ``vline://name?end=a``, ``/dev/ttyUSB0``,
    a pty path) with pyserial's ``serial_for_url``; raise OSError naming the port on failure."""
    if url.startswith("vline://"):
        register_vline_handler()
    try:
        port = serial.serial_for_url(url, baudrate=baudrate, timeout=timeout, write_timeout=1.0)
    except (serial.SerialException, ValueError) as exc:
        raise OSError(f"cannot open serial port {url!r}: {exc}") from exc
    sock = getattr(port, "_socket", None)  # socket://: small frames must not wait for Nagle
    if sock is not None:
        try:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except OSError:
            pass
    return port


class SocketPort:
    """The server side of a TCP byte stream, with the port API the link uses.

    pyserial's ``socket://HOST:PORT`` is a client; this is what it connects to, so that the
    simulated microcontroller can serve a host on another machine or in another terminal.
    """

    def __init__(self, sock: Any, timeout: float | None = 0.01) -> None:
        self._sock = sock
        self.timeout = timeout
        self.port = "tcp peer {}:{}".format(*sock.getpeername()[:2])
        self.is_open = True

    @classmethod
    def listen(cls, host: str, port: int, *, accept_timeout: float | None = None) -> SocketPort:
        """Wait for one client on ``host:port`` (``accept_timeout`` s, None = forever)."""
        with socket.create_server((host, port), reuse_port=False) as server:
            server.settimeout(accept_timeout)
            try:
                sock, _addr = server.accept()
            except TimeoutError as exc:
                raise OSError(
                    f"no client connected to {host}:{port} within {accept_timeout} s"
                ) from exc
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return cls(sock)

    @property
    def in_waiting(self) -> int:
        """Bytes readable now (a peek of what is queued, on any OS)."""
        ready, _, _ = select.select([self._sock], [], [], 0)
        if not ready:
            return 0
        try:
            return len(self._sock.recv(1 << 16, socket.MSG_PEEK))
        except OSError:
            return 0

    def read(self, size: int = 1) -> bytes:
        """Up to ``size`` bytes: waits up to ``timeout`` for the first one."""
        if not self.is_open:
            return b""
        ready, _, _ = select.select([self._sock], [], [], self.timeout)
        if not ready:
            return b""
        try:
            data = self._sock.recv(size)
        except OSError:
            return b""
        if not data:  # the client went away
            self.is_open = False
        return data

    def write(self, data: bytes) -> int:
        """Send all of ``data``."""
        self._sock.sendall(bytes(data))
        return len(data)

    def reset_input_buffer(self) -> None:
        """Discard pending input."""
        while self.in_waiting:
            self._sock.recv(4096)

    def close(self) -> None:
        """Close the connection."""
        if self.is_open:
            self.is_open = False
        self._sock.close()
