"""``wheelintent link ...`` commands: selftest on loop:// and against the simulator, send, monitor."""

from __future__ import annotations

import threading
import time

from wheelintent.cli import main
from wheelintent.firmware_link import McuSim, PtyPort, new_line
from wheelintent.firmware_link.codec import encode_frame
from wheelintent.firmware_link.messages import Heartbeat, Intent, Stop


def test_selftest_loopback_round_trips_every_message_type(capsys):
    assert main(["link", "selftest", "--port", "loop://", "--rounds", "5"]) == 0
    out = capsys.readouterr().out
    for name in ("HELLO", "HEARTBEAT", "INTENT", "STOP", "CONFIG", "CAPS", "ACK", "NACK", "STATUS"):
        assert f"{name:<9}" in out and "FAILED" not in out
    assert "resync after garbage: ok" in out and "selftest: PASSED" in out
    print(out)


def test_selftest_loopback_fails_when_nothing_comes_back(capsys):
    line = new_line()  # the far end exists but nothing is wired back
    assert (
        main(["link", "selftest", "--port", f"vline://{line.name}?end=a", "--timeout", "0.1"]) == 1
    )
    assert "is TX wired to RX" in capsys.readouterr().err
    line.close()


def test_selftest_against_the_simulated_mcu(capsys):
    assert main(["link", "selftest", "--mcu", "--port", "sim", "--timeout", "2"]) == 0
    out = capsys.readouterr().out
    assert "HELLO/CAPS handshake" in out and "selftest: PASSED" in out
    print(out)


def test_send_stop_and_intent_over_a_pty_to_the_simulator(capsys):
    pty = PtyPort()
    sim = McuSim(pty).start()
    try:
        assert (
            main(
                [
                    "link",
                    "send",
                    "--port",
                    pty.slave_path,
                    "intent",
                    "--direction",
                    "left",
                    "--speed",
                    "faster",
                    "--motion-class",
                    "turn_left",
                ]
            )
            == 0
        )
        assert "INTENT acknowledged" in capsys.readouterr().out
        intents = [m for _t, _s, m in sim.applied if isinstance(m, Intent)]
        assert [(m.direction.name, m.speed.name, m.motion_class) for m in intents] == [
            ("LEFT", "FASTER", "turn_left")
        ]
        assert main(["link", "send", "--port", pty.slave_path, "stop", "--reason", "cli test"]) == 0
        assert "STOP acknowledged" in capsys.readouterr().out
        assert Stop("cli test") in [m for _t, _s, m in sim.applied]
        assert (
            main(["link", "send", "--port", pty.slave_path, "config", "--set", "watchdog_ms=900"])
            == 1
        )
        assert "watchdog_ms: 900 is outside 20..500" in capsys.readouterr().err
    finally:
        sim.close()
        pty.close()


def test_send_without_a_microcontroller_is_a_one_line_error(capsys):
    assert main(["link", "send", "--port", "loop://", "--timeout", "0.2", "stop"]) == 1
    assert "no answer to HELLO" in capsys.readouterr().err


def test_monitor_decodes_frames_and_counts_bad_ones(capsys):
    line = new_line()
    writer = line.port("b")

    def feed():
        time.sleep(0.2)
        writer.write(encode_frame(Heartbeat(True, 3000, 42), 1))
        writer.write(b"\x11\x22\x33\x00")
        writer.write(encode_frame(Stop("x"), 2))

    t = threading.Thread(target=feed)
    t.start()
    assert (
        main(
            [
                "link",
                "monitor",
                "--port",
                f"vline://{line.name}?end=a",
                "--count",
                "3",
                "--duration",
                "5",
            ]
        )
        == 0
    )
    t.join()
    captured = capsys.readouterr()
    assert (
        "H->M v1 seq   1 HEARTBEAT tracking=1 frame_rate_cfps=3000 host_time_ms=42" in captured.out
    )
    assert "BAD cobs" in captured.out and "STOP" in captured.out
    assert "3 frame(s), 1 bad" in captured.err
    line.close()


def test_mcu_sim_command_runs_for_its_duration_and_prints_state(capsys):
    line = new_line()
    assert (
        main(
            [
                "link",
                "mcu-sim",
                "--port",
                f"vline://{line.name}?end=b",
                "--duration",
                "0.3",
                "--every",
                "0.1",
                "--json",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) >= 2 and '"state": "NO_SESSION"' in out[0]
    line.close()
