"""A firmware engineer on any OS imports the codec and the host link alone (issue 12)."""

from __future__ import annotations

import subprocess
import sys

_SCRIPT = """
import sys
import serial  # pyserial picks its own platform backend first
for posix_only in ("fcntl", "termios", "tty"):
    sys.modules[posix_only] = None  # then, as on Windows, importing them raises ImportError
before = list(serial.protocol_handler_packages)
from wheelintent.firmware_link import HostLink, decode_frame, encode_frame, Intent, open_port
from wheelintent.firmware_link.codec import FrameDecoder
assert serial.protocol_handler_packages == before, "a URL handler was registered at import"
for heavy in ("wheelintent.firmware_link.mcu_sim", "wheelintent.firmware_link.faults",
              "wheelintent.firmware_link.ptyport"):
    assert heavy not in sys.modules, heavy + " was imported eagerly"
port = open_port("loop://")
link = HostLink(port)
print("ok")
"""


def test_codec_and_host_import_without_posix_modules_or_side_effects():
    proc = subprocess.run(
        [sys.executable, "-c", _SCRIPT], capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "ok"


def test_lazy_names_still_resolve():
    import wheelintent.firmware_link as fl

    assert fl.McuSim.__name__ == "McuSim"
    assert fl.PtyPort.__module__ == "wheelintent.firmware_link.ptyport"
    assert callable(fl.new_line)
