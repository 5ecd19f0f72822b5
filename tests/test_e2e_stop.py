"""End to end (issue 11, "Done when"): camera stand-in -> `wheelintent run` (a real process) -> pty -> McuSim.

The camera stand-in writes YUV4MPEG2 frames of a drawn head into a named pipe at 25 fps (the
runtime reads a FIFO as a live camera); the runtime talks to the simulated motor
microcontroller over a pseudo-terminal, as to a UART. Once the runtime has learned the neutral
pose and reports tracking, the chair is set moving in the simulator (speed level 2, as an
applied "faster" INTENT would: the handmade test bundle is not trained to read a nod from drawn
frames). Then, in turn: kill -9, SIGTERM, SIGINT, a stdout that is never read, a full disk
(--out /dev/full, the run ends), a frozen camera. Each time the MCU's speed must reach 0
within the stated deadline, and the measured time is printed (run with -s to see it).

Deadlines (docs/SAFETY.md "Stop paths"): a STOP from the runtime must start the stop within
STOP_S; the MCU watchdog within its watchdog_ms (300); the runtime's frame timeout within
policy.frame_timeout_s (0.5); then the ramp takes speed / stop_decel_pm_s (2000 pm/s). SLACK
allows for a loaded 2-core test machine.
"""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import cv2
import pytest

pytest.importorskip("onnx")

from signing import sign_for_test, trust_args  # noqa: E402
from testkit import head_frame  # noqa: E402

from wheelintent.export.bundle_writer import write_head_bundle  # noqa: E402
from wheelintent.export.handmade import handmade_head_state  # noqa: E402
from wheelintent.firmware_link import McuSim  # noqa: E402
from wheelintent.firmware_link.messages import Fault, Heartbeat, Stop  # noqa: E402
from wheelintent.firmware_link.ptyport import PtyPort  # noqa: E402

STOP_S = 0.15  # a STOP from the runtime reaches the MCU
WATCHDOG_S = 0.30  # the MCU's watchdog (CONFIG default)
FRAME_TIMEOUT_S = 0.5
STOP_DECEL = 2000.0  # pm/s, CONFIG default
SLACK = 0.25

pytestmark = pytest.mark.slow


class Camera:
    """The camera stand-in: a drawn head, 25 fps of YUV4MPEG2 into a FIFO, until frozen or ended."""

    def __init__(self, path: Path) -> None:
        self.path = path
        os.mkfifo(path)
        self.freeze = threading.Event()
        self.end = threading.Event()
        self.frames = 0
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        img = head_frame()
        frame = b"FRAME\n" + cv2.cvtColor(img, cv2.COLOR_BGR2YUV_I420).tobytes()
        try:
            with open(self.path, "wb", buffering=0) as f:  # waits for the runtime to open it
                f.write(b"YUV4MPEG2 W320 H240 F25:1 Ip A1:1 C420jpeg\n")
                t = time.monotonic()
                while not self.end.is_set():
                    if not self.freeze.is_set():
                        f.write(frame)
                        self.frames += 1
                    t += 0.04
                    time.sleep(max(0.0, t - time.monotonic()))
        except OSError:  # the runtime went away
            pass

    def close(self) -> None:
        self.end.set()
        try:  # unblock an open() still waiting for a reader
            fd = os.open(self.path, os.O_RDONLY | os.O_NONBLOCK)
            os.close(fd)
        except OSError:
            pass
        self._thread.join(2.0)


@pytest.fixture(scope="module")
def rig(tmp_path_factory):
    root = tmp_path_factory.mktemp("e2e")
    bundle = write_head_bundle(
        handmade_head_state(crop_size=24),
        root / "b",
        provenance={"training_data": []},
        policy={"neutral_seconds": 0.4},
    )
    sign_for_test(bundle)
    pty = PtyPort()
    sim = McuSim(pty).start()
    yield root, bundle, pty, sim
    sim.close()


def tracking_beats(sim: McuSim, since: float) -> int:
    with sim._lock:
        return sum(
            1
            for t, _s, m in sim.applied
            if t >= since
            and isinstance(m, Heartbeat)
            and m.tracking
            and m.frame_rate_cfps >= sim.config.min_frame_rate_cfps
        )


def wait_for(predicate, timeout: float) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.002)
    return bool(predicate())


def start(rig, name: str, extra: list[str], **popen) -> tuple[subprocess.Popen, Camera, float]:
    root, bundle, pty, sim = rig
    cam = Camera(root / f"cam-{name}.y4m")
    t0 = time.monotonic()
    cmd = [
        sys.executable,
        "-m",
        "wheelintent.cli",
        "run",
        "--bundle",
        str(bundle),
        *trust_args(bundle),
        "--source",
        str(cam.path),
        "--port",
        pty.slave_path,
        *extra,
    ]
    popen.setdefault("stdout", subprocess.DEVNULL)
    proc = subprocess.Popen(
        cmd, stderr=subprocess.PIPE, env={**os.environ, "OMP_NUM_THREADS": "1"}, **popen
    )
    # the runtime is up, has learned the neutral pose and reports tracking at a good rate
    if not wait_for(lambda: tracking_beats(sim, t0) >= 5, 30.0):
        proc.kill()
        pytest.fail(
            f"{name}: the runtime never reported tracking: {proc.communicate(timeout=10)[1][-3000:]}"
        )
    return proc, cam, t0


def drive(sim: McuSim) -> float:
    """Set the chair moving, as an applied 'faster' INTENT would; wait until it is moving; its speed."""
    with sim._lock:
        sim.level = 2
        sim.stopping = False
        sim.faults &= ~Fault.STOPPED
    assert wait_for(lambda: sim.speed >= 150.0, 5.0), f"the chair did not move: {sim.snapshot()}"
    return sim.speed


def measure(
    sim: McuSim,
    name: str,
    t_fault: float,
    deadline: float,
    *,
    speed: float | None = None,
    t_zero: float | None = None,
) -> tuple[float, str]:
    speed = sim.speed if speed is None else speed
    if t_zero is None:
        assert wait_for(lambda: sim.speed == 0.0, 5.0), (
            f"{name}: the chair is still moving 5 s later"
        )
        t_zero = time.monotonic()
    took = t_zero - t_fault
    with sim._lock:
        stops = [(t, m.reason) for t, _s, m in sim.applied if t >= t_fault and isinstance(m, Stop)]
        trips = [tr for tr in sim.trips if tr.tripped >= t_fault]
    first = min(
        [(t, f"STOP '{r}'") for t, r in stops] + [(tr.tripped, "MCU watchdog") for tr in trips],
        default=(float("nan"), "?"),
    )
    print(
        f"\n{name}: speed {speed:.0f} pm -> 0 in {took * 1000:.0f} ms (deadline {deadline * 1000:.0f} ms); "
        f"first stop: {first[1]} after {(first[0] - t_fault) * 1000:.0f} ms"
    )
    assert took <= deadline, f"{name}: {took:.3f} s > {deadline:.3f} s"
    return took, first[1]


def ramp(speed: float) -> float:
    return speed / STOP_DECEL


def finish(proc: subprocess.Popen, cam: Camera) -> tuple[int, str]:
    try:
        _out, err = proc.communicate(timeout=10)
    finally:
        cam.close()
    return proc.returncode, (err or b"").decode("utf-8", "replace")


def test_every_stop_path_reaches_the_motors(rig) -> None:
    root, _bundle, _pty, sim = rig

    # 1. kill -9: nothing of the runtime runs; the MCU's watchdog stops the chair
    proc, cam, _ = start(rig, "kill", ["--out", os.devnull])
    v = drive(sim)
    t = time.monotonic()
    proc.kill()
    _, how = measure(sim, "kill -9", t, WATCHDOG_S + ramp(v) + SLACK)
    assert how == "MCU watchdog"
    finish(proc, cam)

    # 2, 3. SIGTERM and SIGINT: the runtime sends STOP at once and closes the link
    for sig, rc in ((signal.SIGTERM, 143), (signal.SIGINT, 130)):
        name = signal.Signals(sig).name
        proc, cam, _ = start(rig, name, ["--out", os.devnull])
        v = drive(sim)
        trips = sim.watchdog_trips
        t = time.monotonic()
        proc.send_signal(sig)
        _, how = measure(sim, name, t, STOP_S + ramp(v) + SLACK)
        assert how == f"STOP 'signal {name}'" and sim.watchdog_trips == trips
        code, err = finish(proc, cam)
        assert code == rc, err[-2000:]

    # 4. a stdout that nobody reads: commands keep flowing (no watchdog trip), and a STOP still gets out
    r, w = os.pipe()
    fcntl.fcntl(w, fcntl.F_SETPIPE_SZ, 4096)  # fills after a few records
    try:
        proc, cam, _ = start(rig, "stdout", [], stdout=w)
    finally:
        os.close(w)
    v = drive(sim)
    trips = sim.watchdog_trips
    time.sleep(1.5)  # the pipe is full long before this
    beats = tracking_beats(sim, time.monotonic() - 0.5)
    assert sim.watchdog_trips == trips and beats >= 5, (sim.watchdog_trips, beats)
    t = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    _, how = measure(sim, "stdout blocked, then SIGTERM", t, STOP_S + ramp(v) + SLACK)
    assert how == "STOP 'signal SIGTERM'"
    os.close(r)
    code, err = finish(proc, cam)
    assert code == 143

    # 5. a full disk (--out /dev/full): the run ends (--max-frames) and shutdown still sends STOP first
    proc, cam, t0 = start(rig, "disk", ["--out", "/dev/full", "--max-frames", "100"])
    drive(sim)
    trips = sim.watchdog_trips
    history = []  # (time, speed) until the chair stands
    end = time.monotonic() + 15.0
    while time.monotonic() < end:
        history.append((time.monotonic(), sim.speed))
        if history[-1][1] == 0.0:
            break
        time.sleep(0.002)
    assert history[-1][1] == 0.0, "the chair kept moving after the run ended"
    t_zero = history[-1][0]
    with (
        sim._lock
    ):  # the loop ended at its last heartbeat: from there the shutdown STOP must stop the chair
        t_end = max(t for t, _s, m in sim.applied if isinstance(m, Heartbeat))
    v = max(sp for tt, sp in history if tt <= t_end + 0.01)
    _, how = measure(
        sim, "disk full, run ends", t_end, STOP_S + ramp(v) + SLACK, speed=v, t_zero=t_zero
    )
    assert how == "STOP 'shutdown'" and sim.watchdog_trips == trips
    code, err = finish(proc, cam)
    assert code == 1 and "No space left on device" in err, err[-2000:]

    # 6. a frozen camera: no frame comes; the chair stops by the watchdog (silence) or the frame timeout
    proc, cam, _ = start(rig, "freeze", ["--out", os.devnull])
    v = drive(sim)
    t = time.monotonic()
    cam.freeze.set()
    _, how = measure(
        sim, "camera frozen", t, min(WATCHDOG_S, FRAME_TIMEOUT_S) + 0.04 + ramp(v) + SLACK
    )
    assert wait_for(
        lambda: any(
            isinstance(m, Stop) and m.reason == "frame_timeout" and at >= t
            for at, _s, m in list(sim.applied)
        ),
        5.0,
    ), "the runtime sent no frame_timeout STOP"
    proc.send_signal(signal.SIGTERM)
    code, _err = finish(proc, cam)
    assert code == 143
