"""pyserial URL handler ``vline://NAME?end=a|b[&drop=..&seed=..]``: one end of an in-process line.

Two ports opened with the same NAME and ends ``a`` and ``b`` are connected to each other
through a :class:`wheelintent.firmware_link.faults.Line`, whose two directions can each
drop, corrupt, delay, duplicate, truncate and reorder bytes and add noise (faults.py).
Fault options in the URL apply to what this end *sends*.
"""

from __future__ import annotations

import urllib.parse
from typing import Any

from serial.serialutil import PortNotOpenError, SerialBase, SerialException

from .faults import FaultModel, Line, get_line


class Serial(SerialBase):
    """One end of a named in-process line."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._line: Line | None = None
        self._end = "a"
        self.is_open: bool = False
        super().__init__(*args, **kwargs)

    def open(self) -> None:
        if self.is_open:
            raise SerialException("Port is already open.")
        if self._port is None:
            raise SerialException("Port must be configured before it can be used.")
        parts = urllib.parse.urlsplit(self.portstr)
        if parts.scheme != "vline" or not parts.netloc:
            raise SerialException(f"expected vline://NAME?end=a|b, got {self.portstr!r}")
        options = {k: v[-1] for k, v in urllib.parse.parse_qs(parts.query, True).items()}
        self._end = options.pop("end", "a")
        if self._end not in ("a", "b"):
            raise SerialException(f"vline end must be a or b, got {self._end!r}")
        try:
            model = FaultModel.from_options(options) if options else None
        except ValueError as exc:
            raise SerialException(f"{self.portstr}: {exc}") from exc
        line = self._line = get_line(parts.netloc)
        if model is not None:
            line.set_faults(self._end, model)
        self.is_open = True

    def close(self) -> None:
        self.is_open = False
        super().close()

    def _reconfigure_port(self) -> None:
        """Nothing to configure on an in-process line."""

    @property
    def in_waiting(self) -> int:
        if not self.is_open or self._line is None:
            raise PortNotOpenError()
        return self._line.available(self._end)

    def read(self, size: int = 1) -> bytes:
        if not self.is_open or self._line is None:
            raise PortNotOpenError()
        return self._line.read(self._end, size, self._timeout)

    def write(self, data: bytes) -> int:
        if not self.is_open or self._line is None:
            raise PortNotOpenError()
        self._line.write(self._end, bytes(data))
        return len(data)

    def reset_input_buffer(self) -> None:
        if self._line is not None:
            self._line.clear(self._end)

    def reset_output_buffer(self) -> None:
        """Bytes already on the line cannot be called back."""

    @property
    def out_waiting(self) -> int:
        return 0

    def _update_rts_state(self) -> None:
        pass

    def _update_dtr_state(self) -> None:
        pass

    def _update_break_state(self) -> None:
        pass
