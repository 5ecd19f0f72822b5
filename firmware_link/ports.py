"""Opening serial ports: every port goes through pyserial's ``serial_for_url``; plus a pty pair."""

from __future__ import annotations

import fcntl
import os
import select
import struct
import termios
import time
import tty
from typing import Any

import serial

#: Lets ``serial_for_url("vline://NAME?end=a")`` find firmware_link/protocol_vline.py.
_HANDLER_PACKAGE = "wheelintent.firmware_link"
if _HANDLER_PACKAGE not in serial.protocol_handler_packages:
    serial.protocol_handler_packages.append(_HANDLER_PACKAGE)

DEFAULT_BAUDRATE = 115200


def open_port(url: str, *, timeout: float | None = 0.01, baudrate: int = DEFAULT_BAUDRATE) -> Any:
    """Open ``url`` (``loop://``, ``socket://host:port``, ``vline://name?end=a``, ``/dev/ttyUSB0``,
    a pty path) with pyserial's ``serial_for_url``; raise OSError naming the port on failure."""
    try:
        port = serial.serial_for_url(url, baudrate=baudrate, timeout=timeout, write_timeout=1.0)
    except (serial.SerialException, ValueError) as exc:
        raise OSError(f"cannot open serial port {url!r}: {exc}") from exc
    sock = getattr(port, "_socket", None)  # socket://: small frames must not wait for Nagle
    if sock is not None:
        import socket

        try:
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        except OSError:
            pass
    return port


class PtyPort:
    """The master side of a pseudo-terminal, with the part of pyserial's port API the link uses.

    The other side (``slave_path``) is an ordinary tty device that any program, including
    ``serial_for_url(slave_path)``, opens like a real UART.
    """

    def __init__(self, timeout: float | None = 0.01) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)
        attrs = termios.tcgetattr(self._slave)
        attrs[3] &= ~termios.ECHO
        termios.tcsetattr(self._slave, termios.TCSANOW, attrs)
        self.slave_path = os.ttyname(self._slave)
        self.port = f"pty master of {self.slave_path}"
        self.timeout = timeout
        self.is_open = True

    @property
    def in_waiting(self) -> int:
        """Bytes readable now."""
        buf = fcntl.ioctl(self._master, termios.FIONREAD, b"\0\0\0\0")
        return struct.unpack("I", buf)[0]

    def read(self, size: int = 1) -> bytes:
        """Up to ``size`` bytes: waits up to ``timeout`` for the first one."""
        if not self.is_open:
            return b""
        timeout = self.timeout
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            wait = None if deadline is None else max(0.0, deadline - time.monotonic())
            ready, _, _ = select.select([self._master], [], [], wait)
            if ready:
                try:
                    return os.read(self._master, size)
                except OSError:
                    return b""
            if deadline is not None and time.monotonic() >= deadline:
                return b""

    def write(self, data: bytes) -> int:
        """Write all of ``data``."""
        view = memoryview(bytes(data))
        while view:
            n = os.write(self._master, view)
            view = view[n:]
        return len(data)

    def flush(self) -> None:
        """Nothing to flush: writes go straight to the kernel."""

    def reset_input_buffer(self) -> None:
        """Discard pending input."""
        while self.in_waiting:
            os.read(self._master, 4096)

    def close(self) -> None:
        """Close both ends."""
        if self.is_open:
            self.is_open = False
            os.close(self._master)
            os.close(self._slave)

    def __enter__(self) -> PtyPort:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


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
        import socket

        with socket.create_server((host, port), reuse_port=False) as server:
            server.settimeout(accept_timeout)
            try:
                sock, _addr = server.accept()
            except TimeoutError as exc:
                raise OSError(f"no client connected to {host}:{port} within {accept_timeout} s") from exc
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return cls(sock)

    @property
    def in_waiting(self) -> int:
        """Bytes readable now."""
        buf = fcntl.ioctl(self._sock.fileno(), termios.FIONREAD, b"\0\0\0\0")
        return struct.unpack("I", buf)[0]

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
