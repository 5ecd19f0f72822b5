"""Issue 11, stop paths and runtime inputs (docs/SAFETY.md "Stop paths"): each test names its item.

Every test here failed on e5082d0 (the code before the fix); how is noted in each docstring.
Timing is never asserted here: waits are bounded by generous timeouts and the clocks that the
code accepts are injected; the real stop times are measured by tests/test_e2e_stop.py.
"""

from __future__ import annotations

import fcntl
import io
import json
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

import cv2
import pytest

pytest.importorskip("onnx")

from signing import sign_for_test, trust_args, trust_of  # noqa: E402
from testkit import BrokenSink, head_frame  # noqa: E402

from wheelintent.cli import main  # noqa: E402
from wheelintent.export.bundle_writer import write_head_bundle  # noqa: E402
from wheelintent.export.handmade import handmade_head_state  # noqa: E402
from wheelintent.firmware_link import HostLink, McuSim  # noqa: E402
from wheelintent.firmware_link.codec import Frame as WireFrame  # noqa: E402
from wheelintent.firmware_link.codec import FrameDecoder, encode_frame  # noqa: E402
from wheelintent.firmware_link.messages import (  # noqa: E402
    HOST_TYPES,
    Direction,
    Heartbeat,
    Hello,
    Intent,
    Speed,
    Stop,
)
from wheelintent.runtime.bundle import load_bundle  # noqa: E402
from wheelintent.runtime.capture import Frame, open_folder  # noqa: E402
from wheelintent.runtime.loop import Runtime, run  # noqa: E402
from wheelintent.runtime.recogniser import OnnxRecogniser  # noqa: E402
from wheelintent.runtime.safety import Command, Policy, Watchdog  # noqa: E402
from wheelintent.runtime.sinks import JsonLinesSink, LinkSink, LoggingLink  # noqa: E402


def wait_for(predicate, timeout: float = 5.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.005)
    return bool(predicate())


@pytest.fixture(scope="module")
def bundle_dir(tmp_path_factory) -> Path:
    out = write_head_bundle(
        handmade_head_state(crop_size=24),
        tmp_path_factory.mktemp("b") / "b",
        provenance={"training_data": []},
        policy={"neutral_seconds": 0.4},
    )
    sign_for_test(out)
    return out


@pytest.fixture(scope="module")
def recogniser(bundle_dir: Path) -> OnnxRecogniser:
    return OnnxRecogniser(load_bundle(bundle_dir, trust=trust_of(bundle_dir)))


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    d = tmp_path / "frames"
    d.mkdir()
    img = head_frame()
    for i in range(12):
        cv2.imwrite(str(d / f"{i:03d}.png"), img)
    return d


# ---------------------------------------------------------------------- item 2 (CLI part)


@pytest.mark.parametrize(
    "option,value",
    [
        ("--fps", "nan"),
        ("--fps", "inf"),
        ("--fps", "-1"),
        ("--fps", "0"),
        ("--fps", "abc"),
        ("--neutral-seconds", "inf"),
        ("--neutral-seconds", "-1"),
        ("--neutral-seconds", "nan"),
        ("--min-confidence", "nan"),
        ("--min-confidence", "1.5"),
        ("--confirm", "0"),
        ("--confirm", "2.5"),
        ("--max-frames", "0"),
        ("--threads", "0"),
        ("--threads", "nan"),
    ],
)
def test_item2_run_numbers_are_checked_by_argparse_with_a_clear_message(
    option: str, value: str, bundle_dir: Path, folder: Path, capsys
) -> None:
    """Old code: --fps nan / --neutral-seconds inf|-1 ran on (or raised a traceback), no SystemExit(2)."""
    with pytest.raises(SystemExit) as exc:
        main(
            [
                "run",
                "--bundle",
                str(bundle_dir),
                *trust_args(bundle_dir),
                "--source",
                str(folder),
                option,
                value,
            ]
        )
    err = capsys.readouterr().err
    assert exc.value.code == 2 and f"argument {option}" in err and value in err
    assert "Traceback" not in err


# ---------------------------------------------------------------------- item 5


def test_item5_a_stdout_reader_that_stops_reading_never_blocks_commands(recogniser) -> None:
    """Old code: the loop blocked in the pipe write for good, and so did the stall STOP behind it."""
    r, w = os.pipe()
    fcntl.fcntl(w, fcntl.F_SETPIPE_SZ, 4096)  # a small pipe fills after a few records
    out = JsonLinesSink(os.fdopen(w, "w"), queue_size=8)
    link = LoggingLink()
    rt = Runtime(recogniser, [out, LinkSink(link, 25.0)], source_rate=25.0)

    def work() -> None:
        for i in range(60):
            rt.process(Frame(i, i / 25.0, head_frame(), received=i / 25.0))
        rt.stall("frame_timeout")

    worker = threading.Thread(target=work, daemon=True)
    worker.start()
    worker.join(60.0)
    try:
        assert not worker.is_alive(), "the loop blocked on its output"
        assert ("stop", "frame_timeout") in link.sent
        assert (
            sum(1 for s in link.sent if s[0] == "heartbeat") == 60
        )  # every frame's command went out
        assert out.dropped > 0 and out.dropped + out.lines + len(out._queue) + 1 >= 61
    finally:
        os.close(r)  # the writer thread gets EPIPE and ends
        out.close()


def test_item5_dropped_records_are_reported_when_output_resumes(tmp_path: Path) -> None:
    r, w = os.pipe()
    fcntl.fcntl(w, fcntl.F_SETPIPE_SZ, 4096)
    sink = JsonLinesSink(os.fdopen(w, "w"), queue_size=4)
    big = {"pad": "x" * 2000}
    for _ in range(50):
        sink.window(big, Command("none", "x"))
    assert sink.dropped > 0
    os.set_blocking(r, False)
    got = b""
    end = time.monotonic() + 20.0
    while time.monotonic() < end and not (sink.flush(0.01) and b"records_dropped" in got):
        try:
            got += os.read(r, 65536)
        except BlockingIOError:
            pass
    sink.close()
    try:
        got += os.read(r, 65536)
    except BlockingIOError:
        pass
    os.close(r)
    events = [json.loads(x) for x in got.splitlines() if b"records_dropped" in x]
    assert events and sum(e["count"] for e in events) == sink.dropped


# ---------------------------------------------------------------------- item 6


def test_item6_a_failing_out_at_close_still_sends_the_shutdown_stop(
    bundle_dir: Path, folder: Path, monkeypatch, capsys
) -> None:
    """Old code: closing --out /dev/full raised before the link was closed: no shutdown STOP."""
    link = LoggingLink()
    monkeypatch.setattr("wheelintent.runtime.sinks.open_link", lambda url: link)
    try:
        rc = main(
            [
                "run",
                "--bundle",
                str(bundle_dir),
                *trust_args(bundle_dir),
                "--source",
                str(folder),
                "--out",
                "/dev/full",
                "--port",
                "log:",
            ]
        )
    except OSError:
        rc = "raised"
    assert ("stop", "shutdown") in link.sent and link.sent[-1] == ("close",)
    err = capsys.readouterr().err
    assert rc == 1 and "/dev/full" in err and "No space left" in err


def test_item6_shutdown_stops_the_link_first_whatever_fails_after() -> None:
    from wheelintent.runtime.cli import _shutdown

    order = []
    link = LoggingLink()
    sink = LinkSink(link, 25.0)
    failed = _shutdown(
        [
            ("the link", lambda: (sink.close(), order.append("link"))),
            ("the source", lambda: BrokenSink().close()),
            ("the output", lambda: order.append("out")),
        ]
    )
    assert order == ["link", "out"] and failed == ["the source"]
    assert link.sent[0] == ("stop", "shutdown")


# ---------------------------------------------------------------------- item 7


class SlowAckLink(LoggingLink):
    """A link whose INTENT waits for an ACK that only comes when ``release`` is set (ACK retries)."""

    def __init__(self) -> None:
        super().__init__()
        self.release = threading.Event()
        self.in_intent = threading.Event()

    def send_intent(self, *a, **kw) -> bool:
        self.in_intent.set()
        self.release.wait(30.0)
        return super().send_intent(*a)


DRIVE = Command("drive", "confirmed", "centre_to_down", "straight", "faster", 0.9, 2)


def test_item7_the_ack_wait_never_blocks_the_loop_and_stop_never_waits_behind_it() -> None:
    """Old code: LinkSink held its lock across send_intent, so window() and stop() both waited."""
    link = SlowAckLink()
    sink = LinkSink(link, 25.0)
    try:
        done = threading.Thread(
            target=sink.window,
            args=({"observation": {"ok": True}}, DRIVE, time.monotonic()),
            daemon=True,
        )
        done.start()
        done.join(5.0)
        assert not done.is_alive(), "the perception loop waited for the INTENT's ACK"
        assert link.in_intent.wait(5.0)
        stopper = threading.Thread(target=sink.stop, args=("frame_timeout",), daemon=True)
        stopper.start()
        stopper.join(5.0)
        assert not stopper.is_alive(), "STOP waited behind the INTENT's ACK retries"
        assert ("stop", "frame_timeout") in link.sent and not link.release.is_set()
    finally:
        link.release.set()
        sink.close()


def test_item7_an_intent_decided_before_a_stop_is_never_sent_after_it() -> None:
    link = SlowAckLink()
    sink = LinkSink(link, 25.0)
    try:
        ok = {"observation": {"ok": True}}
        sink.window(ok, DRIVE, time.monotonic())  # the sender takes it, and blocks in its ACK wait
        assert link.in_intent.wait(5.0)
        sink.window(ok, DRIVE, time.monotonic())  # queued behind it ...
        sink.stop("user")  # ... and cancelled by the stop
        link.release.set()
        time.sleep(0.2)
        assert [s[0] for s in link.sent if s[0] in ("intent", "stop")] == ["stop", "intent"]
    finally:
        link.release.set()
        sink.close()


class RecordingPort:
    """A serial port that records what the host writes and never answers."""

    def __init__(self) -> None:
        self.timeout = 0.005
        self.written = bytearray()
        self.lock = threading.Lock()
        self.in_waiting = 0

    def write(self, data: bytes) -> int:
        with self.lock:
            self.written += data
        return len(data)

    def read(self, size: int = 1) -> bytes:
        time.sleep(0.002)
        return b""

    def close(self) -> None:
        pass


def test_item7_host_link_writes_no_intent_retry_after_a_stop() -> None:
    """Old code: the INTENT's ACK retries went on after a STOP from another thread (a retry could drive)."""
    port = RecordingPort()
    link = HostLink(port, ack_timeout=0.05, retries=3, silence_timeout=1e9)
    link._up, link._last_rx = True, time.monotonic()  # a session (no MCU on this port)
    try:
        worker = threading.Thread(
            target=link.send_intent,
            args=("straight", "faster", 0.9, "nod", time.monotonic()),
            daemon=True,
        )
        worker.start()
        assert wait_for(lambda: b"\x00" in port.written[1:])  # the first INTENT frame is out
        link.stop("user")
        worker.join(5.0)
        time.sleep(0.1)
        with port.lock:
            frames = [
                r.msg
                for r in FrameDecoder(accept=HOST_TYPES).feed(bytes(port.written))
                if isinstance(r, WireFrame)
            ]
        first_stop = next(i for i, m in enumerate(frames) if isinstance(m, Stop))
        assert not any(isinstance(m, Intent) for m in frames[first_stop:]), frames
        assert link.stats["intent_cancelled_by_stop"] == 1
    finally:
        link._running = False


def test_item7_a_failing_sink_never_keeps_the_watchdog_stop_from_the_link(recogniser) -> None:
    """Old code: the watchdog called each sink.stop unguarded; the first failure killed its thread."""
    link = LoggingLink()
    rt = Runtime(recogniser, [BrokenSink(), LinkSink(link, 25.0)], source_rate=25.0)
    frames = iter(range(3))

    class Source:
        dropped = 0

        def read(self, timeout=None):
            i = next(frames, None)
            if i is None:
                return None
            if i == 2:  # the loop stalls here: wait for the watchdog's stop (at most 10 s)
                wait_for(lambda: ("stop", "frame_timeout") in link.sent, 10.0)
            return Frame(i, i / 25.0, head_frame())

    run(rt, Source())
    assert ("stop", "frame_timeout") in link.sent


def test_item7_the_watchdog_thread_survives_an_error_and_fires_again() -> None:
    """Old code: Watchdog._run caught nothing: after the first error it never fired again."""
    t = {"now": 0.0}
    calls = []

    def on_stall(reason: str) -> None:
        calls.append(reason)
        if len(calls) == 1:
            raise RuntimeError("link gone")

    dog = Watchdog(0.5, on_stall, period_s=0.002, clock=lambda: t["now"])
    try:
        t["now"] = 1.0
        assert wait_for(lambda: len(calls) == 1)
        dog.kick()
        t["now"] = 2.0
        assert wait_for(lambda: len(calls) == 2), "the watchdog died on its callback's error"
        assert dog.errors == 1 and dog.stalls == 2
    finally:
        dog.close()


# ---------------------------------------------------------------------- item 8


def test_item8_stdin_quit_ends_a_folder_run_without_touching_the_source(
    bundle_dir: Path, tmp_path: Path, monkeypatch, capsys
) -> None:
    """Old code: 'quit' closed the source from the stdin thread; a folder source ignored it (all frames ran)."""
    d = tmp_path / "many"
    d.mkdir()
    img = head_frame()
    for i in range(150):
        cv2.imwrite(str(d / f"{i:03d}.png"), img)
    r, w = os.pipe()
    os.write(w, b"quit\n")
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(os.fdopen(r, "rb")))
    out = tmp_path / "o.jsonl"
    assert (
        main(
            [
                "run",
                "--bundle",
                str(bundle_dir),
                *trust_args(bundle_dir),
                "--source",
                str(d),
                "--out",
                str(out),
                "--stdin-commands",
            ]
        )
        == 0
    )
    os.close(w)
    n = len(out.read_text().splitlines())
    assert n < 150, f"{n} records after 'quit'"


def test_item8_the_stdin_reader_only_requests(recogniser) -> None:
    from wheelintent.runtime.cli import start_stdin_commands

    rt = Runtime(recogniser, [], source_rate=25.0)
    start_stdin_commands(rt, io.StringIO("recentre\nquit\n")).join(5.0)
    assert rt.quit.is_set() and rt._recentre.is_set()


# ---------------------------------------------------------------------- item 9


def test_item9_sigusr1_while_the_bundle_loads_does_not_kill_the_process(
    bundle_dir: Path, folder: Path
) -> None:
    """Old code: the SIGUSR1 handler came after the bundle load: a SIGUSR1 then killed the process (rc -10)."""
    script = (
        "import os, signal, sys\n"
        "import wheelintent.runtime.bundle as b\n"
        "real = b.load_bundle\n"
        "def slow(*a, **k):\n"
        "    os.kill(os.getpid(), signal.SIGUSR1)\n"
        "    return real(*a, **k)\n"
        "b.load_bundle = slow\n"
        "from wheelintent.cli import main\n"
        f"sys.exit(main(['run', '--bundle', {str(bundle_dir)!r}, *{trust_args(bundle_dir)!r}, "
        f"'--source', {str(folder)!r}, "
        "'--out', os.devnull]))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-2000:])


# ---------------------------------------------------------------------- item 10


def test_item10_after_a_loop_stall_the_window_and_confirmation_start_again(recogniser) -> None:
    """Old code: after the watchdog's stop the next frame completed a window of frames from before the stall."""
    link = LoggingLink()
    policy = replace(
        Policy.from_dict(recogniser.bundle.policy), frame_timeout_s=0.2, neutral_seconds=0.0
    )
    rt = Runtime(recogniser, [LinkSink(link, 25.0)], policy=policy, source_rate=25.0)
    n = {"i": 0}

    class Source:
        dropped = 0

        def read(self, timeout=None):
            i = n["i"]
            n["i"] += 1
            if i > 20:
                return None
            if i == 15:
                rt.gate._streak, rt.gate._class = 1, "centre_to_left"  # an intent half confirmed
                assert wait_for(lambda: ("stop", "frame_timeout") in link.sent, 10.0)
            return Frame(i, i / 25.0, head_frame())

    recs = []
    rt.observers.append(lambda f, r, w, rec: recs.append(rec))
    summary = run(rt, Source())
    assert recs[14]["window"]["valid"], recs[14]["window"]  # a full, valid window before the stall
    after = recs[15]
    assert not after["window"]["valid"] and after["window"]["reason"] == "filling"
    assert after["command"]["action"] == "stop" and summary.loop_stalls >= 1
    assert rt.gate._streak == 0 or rt.gate._class != "centre_to_left"


# ---------------------------------------------------------------------- item 11


def test_item11_heartbeats_report_the_measured_frame_rate() -> None:
    """Old code: every heartbeat said the bundle's 25 fps (3.3 fps was reported as 25.00)."""
    link = LoggingLink()
    sink = LinkSink(link, 25.0)
    for i in range(12):
        sink.window({"observation": {"ok": True}}, Command("none", "no_intent"), 100.0 + i / 3.3)
    rates = [s[2] for s in link.sent if s[0] == "heartbeat"]
    assert rates[0] == 0.0  # one frame: no rate measured yet
    assert all(abs(r - 3.3) < 0.05 for r in rates[1:]), rates
    sink.close()


# ---------------------------------------------------------------------- item 12


@pytest.mark.parametrize("fps", [120.0, 5.0])
def test_item12_neutral_learning_counts_source_seconds_not_frames(recogniser, fps: float) -> None:
    """Old code: 0.4 s of neutral was 10 frames at any rate (0.08 s at 120 fps, 2 s at 5 fps)."""
    rt = Runtime(recogniser, [], source_rate=fps)
    assert rt.policy.neutral_seconds == 0.4
    recs = [rt.process(Frame(i, i / fps, head_frame())) for i in range(int(0.6 * fps) + 1)]
    ready_at = next(r["t"] for r in recs if r["neutral"] == "ready")
    assert 0.4 - 1 / fps - 1e-6 <= ready_at <= 0.4 + 1 / fps + 1e-6, ready_at


# ---------------------------------------------------------------------- items 14, 15


class BlockingPort:
    """A line to the host that works until ``block`` is set; then every write hangs (the host stopped reading)."""

    def __init__(self) -> None:
        self.timeout = 0.002
        self.inbox = bytearray()
        self.outbox = bytearray()
        self.lock = threading.Lock()
        self.block = threading.Event()
        self.release = threading.Event()

    @property
    def in_waiting(self) -> int:
        return len(self.inbox)

    def read(self, size: int = 1) -> bytes:
        with self.lock:
            data, self.inbox[:] = bytes(self.inbox[:size]), self.inbox[size:]
        if not data:
            time.sleep(0.001)
        return data

    def write(self, data: bytes) -> int:
        if self.block.is_set():
            self.release.wait(60.0)
        with self.lock:
            self.outbox += data
        return len(data)

    def send(self, msg, seq: int) -> None:
        with self.lock:
            self.inbox += b"\x00" + encode_frame(msg, seq, 1)

    def close(self) -> None:
        self.release.set()


def test_item14_the_mcus_watchdog_runs_while_its_writes_block() -> None:
    """Old code: a write blocked the firmware loop, so the watchdog never stopped the driving chair."""
    t = {"now": 100.0}
    port = BlockingPort()
    sim = McuSim(port, clock=lambda: t["now"], tick=0.001).start()
    try:
        port.send(Hello(1, 1, 7, 5000), 0)
        port.send(Heartbeat(True, 2500, 5010), 1)
        port.send(Intent(Direction.STRAIGHT, Speed.FASTER, 9000, 5005, "nod"), 2)
        assert wait_for(lambda: sim.level == 1)
        port.block.set()  # the host stops reading: every write from now on hangs
        for k in range(
            1, 11
        ):  # 0.5 s of driving, in fake time, heartbeats every 50 ms: the chair speeds up
            port.send(Heartbeat(True, 2500, 5010 + 50 * k), 2 + k)
            assert wait_for(lambda: not port.inbox)
            time.sleep(0.005)
            t["now"] += 0.05
        assert wait_for(lambda: sim.speed > 0) and sim.watchdog_trips == 0
        t["now"] += 1.0  # no heartbeat for a second: far past the 300 ms watchdog
        assert wait_for(lambda: sim.watchdog_trips == 1 and sim.level == 0), (
            "the watchdog froze with the line"
        )
        t["now"] += 1.0
        assert wait_for(lambda: sim.speed == 0.0)
        end = (
            time.monotonic() + 20.0
        )  # STATUS keeps coming every 100 ms: past the transmit queue, frames are dropped
        while sim.tx_dropped == 0 and time.monotonic() < end:
            t["now"] += 0.1
            time.sleep(0.005)
        assert sim.tx_dropped > 0 and sim.state.name == "IDLE"
    finally:
        port.release.set()
        sim.close()


def test_item15_the_mcus_record_of_applied_messages_is_bounded() -> None:
    """Old code: McuSim.applied grew by one entry per heartbeat, without limit."""
    from wheelintent.firmware_link.mcu_sim import APPLIED_KEPT

    t = {"now": 100.0}
    port = BlockingPort()
    sim = McuSim(port, clock=lambda: t["now"], tick=0)
    port.send(Hello(1, 1, 7, 5000), 0)
    sim.step()
    n = APPLIED_KEPT + 500
    for k in range(n):
        port.send(Heartbeat(True, 2500, 5001 + k), (k + 1) & 0xFF)
        if k % 200 == 0:
            t["now"] += 0.01
            sim.step()
    while port.in_waiting:
        sim.step()
    assert sim.applied_total == n + 1 and len(sim.applied) <= APPLIED_KEPT
    assert sim.snapshot()["applied"] == n + 1
    assert isinstance(sim.applied[-1][2], Heartbeat) and sim.applied[-1][2].host_time_ms == 5000 + n
    sim.close()


# ---------------------------------------------------------------------- item 16


def _video(path: Path, n: int = 30) -> Path:
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 25.0, (320, 240))
    for _ in range(n):
        vw.write(head_frame())
    vw.release()
    return path


@pytest.mark.parametrize("option", ["--out", "--annotate"])
@pytest.mark.parametrize("spelling", ["same", "dotted", "symlink", "hardlink"])
def test_item16_an_output_equal_to_the_source_is_refused_before_any_frame(
    option: str, spelling: str, bundle_dir: Path, tmp_path: Path, monkeypatch, capsys
) -> None:
    """Old code: --out/--annotate equal to --source overwrote the input video."""
    video = _video(tmp_path / "in.avi")
    before = video.read_bytes()
    other = {
        "same": str(video),
        "dotted": str(tmp_path / "." / "sub" / ".." / "in.avi"),
        "symlink": str(tmp_path / "link.avi"),
        "hardlink": str(tmp_path / "hard.avi"),
    }[spelling]
    (tmp_path / "sub").mkdir()
    if spelling == "symlink":
        os.symlink(video, other)
    elif spelling == "hardlink":
        os.link(video, other)
    monkeypatch.setattr(
        "wheelintent.runtime.capture.open_source",
        lambda *a, **k: pytest.fail("a frame source was opened"),
    )
    rc = main(
        [
            "run",
            "--bundle",
            str(bundle_dir),
            *trust_args(bundle_dir),
            "--source",
            str(video),
            option,
            other,
        ]
    )
    err = capsys.readouterr().err
    assert rc == 1 and "--source" in err and "overwrite" in err and "Traceback" not in err
    assert video.read_bytes() == before


@pytest.mark.parametrize(
    "where,message",
    [
        ("missing/out.jsonl", "does not exist"),
        ("adir", "is a directory"),
        ("/proc/wheelintent-out", "pseudo-filesystem"),
        ("/proc/self/comm", "pseudo-filesystem"),
    ],
)
@pytest.mark.parametrize("option", ["--out", "--annotate"])
def test_item16_bad_output_paths_are_clear_errors_before_any_frame(
    option: str,
    where: str,
    message: str,
    bundle_dir: Path,
    folder: Path,
    tmp_path: Path,
    monkeypatch,
    capsys,
) -> None:
    """Old code: tracebacks (FileNotFoundError, IsADirectoryError, PermissionError), or writing into /proc."""
    (tmp_path / "adir").mkdir()
    target = where if where.startswith("/") else str(tmp_path / where)
    monkeypatch.setattr(
        "wheelintent.runtime.capture.open_source",
        lambda *a, **k: pytest.fail("a frame source was opened"),
    )
    rc = main(
        [
            "run",
            "--bundle",
            str(bundle_dir),
            *trust_args(bundle_dir),
            "--source",
            str(folder),
            option,
            target,
        ]
    )
    err = capsys.readouterr().err
    assert rc == 1 and message in err and option in err and "Traceback" not in err


def test_item16_out_and_annotate_must_differ(
    bundle_dir: Path, folder: Path, tmp_path: Path, capsys
) -> None:
    p = str(tmp_path / "x.mp4")
    assert (
        main(
            [
                "run",
                "--bundle",
                str(bundle_dir),
                *trust_args(bundle_dir),
                "--source",
                str(folder),
                "--out",
                p,
                "--annotate",
                p,
            ]
        )
        == 1
    )
    assert "is also --out" in capsys.readouterr().err


# ---------------------------------------------------------------------- item 18


def test_item18_a_frame_of_another_size_stops_the_chair_and_says_why(
    bundle_dir: Path, tmp_path: Path
) -> None:
    """Old code: a folder of mixed frame sizes was decided on frame by frame, without a word."""
    d = tmp_path / "mixed"
    d.mkdir()
    for i in range(30):
        img = head_frame() if i != 20 else cv2.resize(head_frame(), (160, 120))
        cv2.imwrite(str(d / f"{i:03d}.png"), img)
    src = open_folder(d, 25.0)
    frames = [src.read() for _ in range(30)]
    assert (
        frames[20].image is None and "is 160x120, the first frame was 320x240" in frames[20].reason
    )
    assert all(f.image is not None for i, f in enumerate(frames) if i != 20)
    out = tmp_path / "o.jsonl"
    assert (
        main(
            [
                "run",
                "--bundle",
                str(bundle_dir),
                *trust_args(bundle_dir),
                "--source",
                str(d),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    rec = [json.loads(x) for x in out.read_text().splitlines()][20]
    assert rec["command"]["action"] == "stop" and "the first frame was 320x240" in rec["reason"]


def test_item18_a_truncated_video_ends_with_a_stop_that_says_so(
    bundle_dir: Path, tmp_path: Path, capsys
) -> None:
    """Old code: a truncated video just ended, as if it were complete."""
    video = _video(tmp_path / "v.avi", 40)
    data = video.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(data[: len(data) // 2])
    out = tmp_path / "o.jsonl"
    assert (
        main(
            [
                "run",
                "--bundle",
                str(bundle_dir),
                *trust_args(bundle_dir),
                "--source",
                str(cut),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    last = json.loads(out.read_text().splitlines()[-1])
    assert last["event"] == "stop" and "of the 40 frames its header states" in last["reason"]
    assert "truncated" in capsys.readouterr().err


def test_signals_are_restored_after_an_in_process_run(bundle_dir: Path, folder: Path) -> None:
    before = (
        signal.getsignal(signal.SIGTERM),
        signal.getsignal(signal.SIGUSR1),
        signal.pthread_sigmask(signal.SIG_BLOCK, []),
    )
    assert (
        main(
            [
                "run",
                "--bundle",
                str(bundle_dir),
                *trust_args(bundle_dir),
                "--source",
                str(folder),
                "--out",
                os.devnull,
            ]
        )
        == 0
    )
    after = (
        signal.getsignal(signal.SIGTERM),
        signal.getsignal(signal.SIGUSR1),
        signal.pthread_sigmask(signal.SIG_BLOCK, []),
    )
    assert before == after


def test_item16_streams_stay_valid_outputs(tmp_path: Path) -> None:
    from wheelintent.runtime.cli import check_output

    for stream in ("/dev/null", "/dev/full"):
        assert check_output("--out", stream, str(tmp_path), {}) == Path(stream)
