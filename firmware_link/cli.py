"""``wheelintent link ...``: self-test a port, be the microcontroller, monitor a line, send a command."""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from typing import Any

from wheelintent.errors import CliError

_PORT_HELP = (
    "pyserial port or URL: /dev/ttyUSB0, a pty path, loop://, socket://HOST:PORT, "
    "vline://NAME?end=a (in-process)"
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "link",
        help="the serial link to the motor microcontroller",
        description="Tools for the wheelchair serial protocol (docs/PROTOCOL.md): test a "
        "port, simulate the motor microcontroller, decode a line, send commands.",
    )
    lsub = p.add_subparsers(dest="link_command", metavar="ACTION", required=True)

    s = lsub.add_parser(
        "selftest",
        help="round-trip every message type through a port",
        description="Without --mcu: write one frame of every message type (plus garbage "
        "to test resynchronisation) and check each comes back byte-exact; on loop:// this "
        "tests the codec, on a real port with TX wired to RX it tests the cable and UART. "
        "With --mcu: handshake with a microcontroller on the port and exercise CONFIG, "
        "HEARTBEAT, INTENT, STATUS and STOP. Exits 1 on any failure.",
    )
    s.add_argument(
        "--port", required=True, help=_PORT_HELP + "; with --mcu also 'sim' (a simulator on a pty)"
    )
    s.add_argument(
        "--mcu", action="store_true", help="test against a microcontroller instead of a loopback"
    )
    s.add_argument(
        "--rounds", type=int, default=20, help="loopback rounds for the latency figure (default 20)"
    )
    s.add_argument(
        "--timeout", type=float, default=0.5, help="seconds to wait for each echo (default 0.5)"
    )
    s.set_defaults(func=_selftest)

    m = lsub.add_parser(
        "mcu-sim",
        help="be the motor microcontroller on a port",
        description="Run the simulated motor microcontroller (speed levels, steering, ramps, "
        "watchdog, faults) on a port and print its state. --port pty makes a pseudo-terminal "
        "and prints its path for the host to open; --port tcp:HOST:PORT waits for one host "
        "connecting with socket://HOST:PORT.",
    )
    m.add_argument("--port", required=True, help=_PORT_HELP + ", 'pty', or tcp:HOST:PORT (listen)")
    m.add_argument(
        "--duration", type=float, default=0.0, help="seconds to run (default: until Ctrl-C)"
    )
    m.add_argument(
        "--every",
        type=float,
        default=1.0,
        help="print the state every this many seconds (default 1)",
    )
    m.add_argument("--json", action="store_true", help="print the state as JSON lines")
    m.set_defaults(func=_mcu_sim)

    mo = lsub.add_parser(
        "monitor",
        help="decode and print every frame on a port",
        description="A protocol analyser: decode and print every frame read from the port, "
        "with bad frames and their drop reason, and totals at the end.",
    )
    mo.add_argument("--port", required=True, help=_PORT_HELP)
    mo.add_argument(
        "--duration", type=float, default=0.0, help="seconds to listen (default: until Ctrl-C)"
    )
    mo.add_argument(
        "--count", type=int, default=0, help="stop after this many frames (good or bad)"
    )
    mo.add_argument("--hex", action="store_true", help="also print each frame's bytes")
    mo.set_defaults(func=_monitor)

    se = lsub.add_parser(
        "send",
        help="handshake and send one command",
        description="Open the port, run the HELLO handshake and send one command; prints "
        "the MCU's answer and latest STATUS. Exits 1 if it was not acknowledged.",
    )
    se.add_argument("--port", required=True, help=_PORT_HELP)
    se.add_argument(
        "--timeout", type=float, default=1.0, help="handshake timeout in seconds (default 1)"
    )
    ssub = se.add_subparsers(dest="send_command", metavar="COMMAND", required=True)
    st = ssub.add_parser(
        "stop", help="send STOP", description="Send STOP (accepted in every state)."
    )
    st.add_argument("--reason", default="cli", help="reason text (default 'cli')")
    it = ssub.add_parser(
        "intent", help="send one INTENT", description="Send one INTENT (after a HEARTBEAT)."
    )
    it.add_argument("--direction", choices=("straight", "left", "right"), default="straight")
    it.add_argument("--speed", choices=("keep", "faster", "slower"), default="keep")
    it.add_argument("--confidence", type=float, default=1.0, help="0..1 (default 1)")
    it.add_argument(
        "--motion-class", default="cli", help="class name, printable ASCII, <= 16 chars"
    )
    hb = ssub.add_parser("heartbeat", help="send one HEARTBEAT", description="Send one HEARTBEAT.")
    hb.add_argument("--no-tracking", action="store_true", help="report tracking lost")
    hb.add_argument("--frame-rate", type=float, default=30.0, help="frames per second (default 30)")
    cf = ssub.add_parser(
        "config",
        help="send CONFIG",
        description="Send CONFIG: the MCU defaults with the "
        "given fields changed, e.g. --set watchdog_ms=200 --set max_level=3.",
    )
    cf.add_argument(
        "--set", action="append", default=[], metavar="FIELD=VALUE", help="a CONFIG field"
    )
    se.set_defaults(func=_send)


def _error(message: str) -> Exception:
    return CliError(message)


def _sample_messages() -> list[tuple[Any, int]]:
    from .vectors import build_vectors, message_from_fields

    seen: dict[str, tuple[Any, int]] = {}
    for vec in build_vectors()["valid"]:
        seen.setdefault(vec["type"], (message_from_fields(vec["type"], vec["fields"]), vec["seq"]))
    return list(seen.values())


def _read_frames(port: Any, decoder: Any, want: int, timeout: float) -> list[Any]:
    out: list[Any] = []
    deadline = time.monotonic() + timeout
    while len(out) < want and time.monotonic() < deadline:
        data = port.read(port.in_waiting or 1)
        if data:
            out.extend(decoder.feed(data))
    return out


def _selftest(args: argparse.Namespace) -> int:
    if args.mcu:
        return _selftest_mcu(args)
    from .codec import Frame, FrameDecoder, encode_frame
    from .ports import open_port

    try:
        port = open_port(args.port, timeout=0.01)
    except OSError as exc:
        raise _error(str(exc)) from exc
    failures = 0
    decoder = FrameDecoder()
    try:
        port.reset_input_buffer()
        for msg, seq in _sample_messages():
            wire = encode_frame(msg, seq)
            port.write(wire)
            got = _read_frames(port, decoder, 1, args.timeout)
            ok = (
                len(got) == 1
                and isinstance(got[0], Frame)
                and got[0].msg == msg
                and got[0].seq == seq
            )
            failures += not ok
            print(
                f"{msg.TYPE.name:<9} seq {seq:3d} {len(wire):2d} bytes: {'ok' if ok else f'FAILED, got {got}'}"
            )
            if not got and msg.TYPE.name == "HELLO":
                raise _error(
                    f"no bytes came back on {args.port} within {args.timeout:g} s: is TX wired to "
                    "RX (or is this a microcontroller? then use --mcu)"
                )
        msg, seq = _sample_messages()[2]
        port.write(b"\x13\x37\xff\x42\x00" + encode_frame(msg, seq))
        got = _read_frames(port, decoder, 2, args.timeout)
        ok = (
            len(got) == 2
            and not isinstance(got[0], Frame)
            and isinstance(got[1], Frame)
            and got[1].msg == msg
        )
        failures += not ok
        print(f"resync after garbage: {'ok' if ok else f'FAILED, got {got}'}")
        rtts = []
        for i in range(max(0, args.rounds)):
            t0 = time.perf_counter()
            port.write(encode_frame(msg, i & 0xFF))
            got = _read_frames(port, decoder, 1, args.timeout)
            if len(got) == 1 and isinstance(got[0], Frame):
                rtts.append((time.perf_counter() - t0) * 1000)
            else:
                failures += 1
        if rtts:
            print(
                f"loopback round trip over {len(rtts)} frames: median {statistics.median(rtts):.3f} ms, "
                f"max {max(rtts):.3f} ms"
            )
    finally:
        port.close()
    print("selftest: " + ("PASSED" if not failures else f"FAILED ({failures} failure(s))"))
    return 1 if failures else 0


def _selftest_mcu(args: argparse.Namespace) -> int:
    from .host import HostLink, LinkError

    sim = pty = None
    url = args.port
    if url == "sim":
        from .mcu_sim import McuSim
        from .ptyport import PtyPort

        pty = PtyPort()
        sim = McuSim(pty).start()
        url = pty.slave_path
        print(f"simulated MCU on {url}")
    failures = 0

    def check(name: str, ok: bool, detail: str = "") -> None:
        nonlocal failures
        failures += not ok
        print(f"{name:<28} {'ok' if ok else 'FAILED'} {detail}".rstrip())

    try:
        try:
            link = HostLink.open(url, handshake_timeout=max(args.timeout, 0.2))
        except LinkError as exc:
            raise _error(str(exc)) from exc
        with link:
            check("HELLO/CAPS handshake", link.is_up)
            check("CONFIG watchdog_ms=300", link.send_config(watchdog_ms=300))
            link.heartbeat(True, 30.0)
            rtts = []
            for speed in ("faster", "keep", "slower"):
                time.sleep(0.01)  # windows are distinct in ms (the MCU refuses a window not newer)
                t0 = time.perf_counter()
                ok = link.send_intent("straight", speed, 0.9, "selftest", time.monotonic())
                rtts.append((time.perf_counter() - t0) * 1000)
                check(f"INTENT {speed}", ok, f"{rtts[-1]:.2f} ms")
                link.heartbeat(True, 30.0)
            status = link.wait_status(0.5)
            check("STATUS received", status is not None, str(status) if status else "")
            t0 = time.perf_counter()
            link.stop("selftest")
            check(
                "STOP",
                link.is_up and link.stats["stop_acked"] == 1,
                f"{(time.perf_counter() - t0) * 1000:.2f} ms",
            )
    finally:
        if sim is not None:
            sim.close()
        if pty is not None:
            pty.close()
    print("selftest: " + ("PASSED" if not failures else f"FAILED ({failures} failure(s))"))
    return 1 if failures else 0


def _mcu_sim(args: argparse.Namespace) -> int:
    from .mcu_sim import McuSim
    from .ptyport import PtyPort

    pty = None
    if args.port == "pty":
        pty = PtyPort()
        port: Any = pty
        print(f"simulated MCU on {pty.slave_path} (open this path on the host)", flush=True)
    elif args.port.startswith("tcp:"):
        from .ports import SocketPort

        host, _sep, tcp_port = args.port[4:].rpartition(":")
        if not tcp_port.isdigit():
            raise _error(f"--port {args.port!r}: expected tcp:HOST:PORT, e.g. tcp:127.0.0.1:5555")
        print(
            f"simulated MCU waiting for a host on socket://{host or '0.0.0.0'}:{tcp_port}",
            flush=True,
        )
        try:
            port = SocketPort.listen(
                host or "0.0.0.0",
                int(tcp_port),
                accept_timeout=args.duration if args.duration > 0 else None,
            )
        except OSError as exc:
            raise _error(str(exc)) from exc
    else:
        port = args.port
    try:
        sim = McuSim(port)
    except OSError as exc:
        raise _error(str(exc)) from exc
    end = time.monotonic() + args.duration if args.duration > 0 else float("inf")
    next_print = time.monotonic()
    try:
        while time.monotonic() < end:
            sim.step()
            if time.monotonic() >= next_print:
                next_print += max(0.05, args.every)
                snap = sim.snapshot()
                if args.json:
                    print(json.dumps(snap), flush=True)
                else:
                    print(
                        f"{snap['state']:<10} level {snap['level']} speed {snap['speed_pm']:6.1f} pm "
                        f"steering {snap['steering_pm']:+7.1f} pm faults {','.join(snap['faults']) or '-'} "
                        f"trips {snap['watchdog_trips']} rx {snap['rx_ok']} dropped {snap['dropped'] or 0}",
                        flush=True,
                    )
    finally:
        sim.close()
        if pty is not None:
            pty.close()
    return 0


def _monitor(args: argparse.Namespace) -> int:
    from collections import Counter

    from .codec import BadFrame, FrameDecoder
    from .ports import open_port
    from .vectors import message_fields

    try:
        port = open_port(args.port, timeout=0.05)
    except OSError as exc:
        raise _error(str(exc)) from exc
    decoder = FrameDecoder()
    counts: Counter[str] = Counter()
    start = time.monotonic()
    end = start + args.duration if args.duration > 0 else float("inf")
    total = 0
    try:
        while time.monotonic() < end and not (args.count and total >= args.count):
            data = port.read(port.in_waiting or 1)
            for r in decoder.feed(data) if data else ():
                total += 1
                t = time.monotonic() - start
                if isinstance(r, BadFrame):
                    counts[f"bad {r.reason.value}"] += 1
                    print(
                        f"{t:9.3f} BAD {r.reason.value}: {r.detail}"
                        + (f" [{r.raw.hex()}]" if args.hex else "")
                    )
                else:
                    counts[r.msg.TYPE.name] += 1
                    side = "M->H" if r.msg.TYPE & 0x80 else "H->M"
                    fields = " ".join(f"{k}={v}" for k, v in message_fields(r.msg).items())
                    print(
                        f"{t:9.3f} {side} v{r.version} seq {r.seq:3d} {r.msg.TYPE.name:<9} {fields}",
                        flush=True,
                    )
    except KeyboardInterrupt:
        pass
    finally:
        port.close()
    bad = sum(v for k, v in counts.items() if k.startswith("bad "))
    print(
        f"{total} frame(s), {bad} bad: "
        + (", ".join(f"{k} {v}" for k, v in sorted(counts.items())) or "none"),
        file=sys.stderr,
    )
    return 0


def _send(args: argparse.Namespace) -> int:
    from .host import HostLink, LinkError

    try:
        link = HostLink.open(args.port, handshake_timeout=args.timeout)
    except LinkError as exc:
        raise _error(str(exc)) from exc
    ok = True
    with link:
        try:
            if args.send_command == "stop":
                link.stop(args.reason)
                ok = link.stats["stop_acked"] == 1
                print("STOP " + ("acknowledged" if ok else "NOT acknowledged"))
            elif args.send_command == "intent":
                link.heartbeat(True, 30.0)
                ok = link.send_intent(
                    args.direction, args.speed, args.confidence, args.motion_class, time.monotonic()
                )
                nacks = {k: v for k, v in link.stats.items() if k.startswith("nack_")}
                print(
                    "INTENT "
                    + ("acknowledged" if ok else f"NOT applied {nacks or link.down_reason}")
                )
            elif args.send_command == "heartbeat":
                link.heartbeat(not args.no_tracking, args.frame_rate)
                print("HEARTBEAT sent")
            else:
                limits = {}
                for item in args.set:
                    key, sep, value = item.partition("=")
                    if not sep or not value.strip().isdigit():
                        raise _error(f"--set {item!r}: expected FIELD=INTEGER")
                    limits[key.strip()] = int(value)
                ok = link.send_config(**limits)
                print("CONFIG " + ("acknowledged" if ok else "NOT applied"))
        except ValueError as exc:
            raise _error(str(exc)) from exc
        status = link.wait_status(0.3)
        if status is not None:
            print(f"STATUS {status}")
    return 0 if ok else 1
