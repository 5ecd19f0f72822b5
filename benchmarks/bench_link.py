"""Benchmark of the serial link (docs/PROTOCOL.md): INTENT -> ACK round trip over a pty to the
simulated microcontroller (goal: median <= 2 ms), and Python codec throughput (goal: >= 100,000
frames per second each way).

    .venv/bin/python benchmarks/bench_link.py [--rounds 500] [--frames 200000] [--json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

from wheelintent.firmware_link import HostLink, McuSim, PtyPort
from wheelintent.firmware_link.codec import FrameDecoder, decode_frame, encode_frame
from wheelintent.firmware_link.messages import (
    Ack,
    Direction,
    Heartbeat,
    Intent,
    McuState,
    MsgType,
    Speed,
    Status,
)

RTT_GOAL_MS = 2.0
FPS_GOAL = 100_000


def bench_rtt(rounds: int) -> dict[str, float]:
    """Median/p90/max INTENT -> ACK round trip over a pty, in ms."""
    pty = PtyPort()
    sim = McuSim(pty).start()
    try:
        with HostLink.open(pty.slave_path, ack_timeout=0.2) as link:
            link.heartbeat(True, 30.0)
            times = []
            nacked = 0
            last_ms = -1
            for i in range(rounds + 20):
                now = time.monotonic()
                while int(round(now * 1000)) <= last_ms:  # each window newer (in ms) than the last
                    time.sleep(0.0002)
                    now = time.monotonic()
                last_ms = int(round(now * 1000))
                if i % 10 == 0:
                    link.heartbeat(True, 30.0)
                t0 = time.perf_counter()
                ok = link.send_intent("straight", "keep", 0.9, "bench", now)
                dt = (time.perf_counter() - t0) * 1000
                if i >= 20:  # warm-up rounds excluded
                    times.append(dt)
                    nacked += not ok
            times.sort()
            return {
                "median_ms": statistics.median(times),
                "p90_ms": times[int(0.9 * len(times))],
                "max_ms": times[-1],
                "rounds": len(times),
                "not_acked": nacked,
                "retries": link.stats["retries"],
            }
    finally:
        sim.close()
        pty.close()


def bench_codec(n: int) -> dict[str, float]:
    """Encode and decode frames per second (a mix of the common frame types)."""
    msgs = [
        (Intent(Direction.LEFT, Speed.FASTER, 8765, 123456, "turn_left"), 3),
        (Heartbeat(True, 3000, 987654), 4),
        (Ack(3, MsgType.INTENT), 5),
        (Status(McuState.DRIVING, 2, 5, 400, -500, 0, 1, 1234, 5, 3, 987654), 6),
    ]
    items = [msgs[i % len(msgs)] for i in range(n)]
    t0 = time.perf_counter()
    wires = [encode_frame(m, s) for m, s in items]
    t_enc = time.perf_counter() - t0
    bodies = [w[:-1] for w in wires]
    t0 = time.perf_counter()
    for b in bodies:
        decode_frame(b)
    t_dec = time.perf_counter() - t0
    stream = b"".join(wires)
    chunk = 4096
    t0 = time.perf_counter()
    dec = FrameDecoder()
    got = 0
    for i in range(0, len(stream), chunk):
        got += len(dec.feed(stream[i : i + chunk]))
    t_stream = time.perf_counter() - t0
    assert got == n
    return {
        "encode_fps": n / t_enc,
        "decode_fps": n / t_dec,
        "stream_decode_fps": n / t_stream,
        "frames": n,
        "mean_frame_bytes": len(stream) / n,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--rounds", type=int, default=500, help="INTENT round trips to time (default 500)"
    )
    ap.add_argument(
        "--frames", type=int, default=200_000, help="frames for the codec figures (default 200000)"
    )
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    args = ap.parse_args(argv)
    codec = bench_codec(args.frames)
    rtt = bench_rtt(args.rounds)
    ok = (
        rtt["median_ms"] <= RTT_GOAL_MS
        and codec["encode_fps"] >= FPS_GOAL
        and min(codec["decode_fps"], codec["stream_decode_fps"]) >= FPS_GOAL
    )
    if args.json:
        print(json.dumps({"rtt": rtt, "codec": codec, "goals_met": ok}))
    else:
        print(
            f"INTENT -> ACK over a pty: median {rtt['median_ms']:.3f} ms, p90 {rtt['p90_ms']:.3f} ms, "
            f"max {rtt['max_ms']:.3f} ms over {rtt['rounds']} rounds ({rtt['not_acked']} not ACKed, "
            f"{rtt['retries']} retries); goal median <= {RTT_GOAL_MS} ms"
        )
        print(
            f"codec: encode {codec['encode_fps']:,.0f} frames/s, decode {codec['decode_fps']:,.0f} frames/s, "
            f"stream decode {codec['stream_decode_fps']:,.0f} frames/s "
            f"({codec['mean_frame_bytes']:.1f} bytes/frame); goal >= {FPS_GOAL:,} each way"
        )
        print("goals " + ("met" if ok else "NOT met"))
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
