"""A pseudo-terminal pair with the port API the link uses (POSIX only: fcntl, termios, tty)."""

from __future__ import annotations

import fcntl
import os
import select
import struct
import termios
import time
import tty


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
