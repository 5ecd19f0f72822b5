"""Property-based fuzzing of the decoders, Python and C: random bytes, bit flips, oversize lengths.

No crash, no exception, no false accept beyond what the CRC allows, resync after every garbage
run; and the C reference decoder gives exactly the Python decoder's answer on every input.
"""

from __future__ import annotations

import random

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_link_strategies import messages

from wheelintent.firmware_link.c_runner import CRunner, build_runner, canonical, find_compiler
from wheelintent.firmware_link.cobs import cobs_decode, cobs_encode
from wheelintent.firmware_link.codec import BadFrame, DropReason, Frame, FrameDecoder, encode_frame
from wheelintent.firmware_link.crc import crc16
from wheelintent.firmware_link.messages import MAX_PAYLOAD, Direction, Heartbeat, Intent, Speed

frames = st.tuples(messages(), st.integers(0, 255)).map(
    lambda ms: (ms[0], ms[1], encode_frame(*ms))
)


@settings(max_examples=400)
@given(st.binary(max_size=400))
def test_random_bytes_never_raise_and_never_yield_a_frame_without_a_valid_crc(data):
    results = FrameDecoder().feed(data)
    segments = [seg for seg in data.split(b"\x00")[:-1] if seg]  # complete runs only
    assert len(results) == len(segments)
    for r, seg in zip(results, segments, strict=True):
        assert isinstance(r, (Frame, BadFrame))
        if isinstance(r, Frame):  # only if the garbage happens to carry a correct CRC
            raw = cobs_decode(seg)
            assert crc16(raw[:-2]) == int.from_bytes(raw[-2:], "little") == r.crc


@settings(max_examples=300)
@given(frames, st.binary(max_size=120), st.data())
def test_resync_after_any_garbage_run(frame, garbage, data):
    msg, seq, wire = frame
    dec = FrameDecoder()
    out = dec.feed(garbage + b"\x00" + wire)
    assert isinstance(out[-1], Frame) and out[-1].msg == msg and out[-1].seq == seq
    assert dec.pending() == 0


@settings(max_examples=300)
@given(frames, st.data())
def test_bit_flips_are_rejected(frame, data):
    msg, seq, wire = frame
    body = bytearray(wire[:-1])
    nflips = data.draw(st.integers(1, 3))
    positions = data.draw(
        st.lists(st.integers(0, len(body) * 8 - 1), min_size=nflips, max_size=nflips, unique=True)
    )
    for p in positions:
        body[p // 8] ^= 1 << (p % 8)
    out = FrameDecoder().feed(bytes(body) + b"\x00")
    # A flip can create a 0x00 (splitting the frame) or change COBS structure; whatever happens,
    # nothing but the exact original message may come out, and 1..3 bit errors in the
    # un-stuffed frame are always caught by CRC-16/IBM-3740.
    for r in out:
        if isinstance(r, Frame):
            assert (r.msg, r.seq) == (msg, seq) and bytes(body) == wire[:-1]


def test_false_accept_rate_of_random_frames_is_what_the_crc_allows():
    """Well-formed frames with random bodies and random CRCs: about 1/65536 pass the CRC."""
    rng = random.Random(1234)
    n = 60000
    passed_crc = 0
    for _ in range(n):
        payload = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 24)))
        raw = bytes([1, rng.choice([2, 3, 4, 5]), rng.randrange(256), len(payload)]) + payload
        raw += rng.randrange(65536).to_bytes(2, "little")
        r = FrameDecoder().feed(cobs_encode(raw) + b"\x00")[0]
        if not (isinstance(r, BadFrame) and r.reason is DropReason.CRC):
            passed_crc += 1
    print(f"\nrandom frames passing the CRC: {passed_crc}/{n} (expected ~{n / 65536:.1f})")
    assert passed_crc <= 8


@settings(max_examples=200)
@given(st.integers(0, 255), st.binary(max_size=MAX_PAYLOAD + 40))
def test_oversize_and_lying_length_fields_are_length_errors(length, payload):
    raw = bytes([1, 2, 0, length]) + payload
    raw += crc16(raw).to_bytes(2, "little")
    [r] = FrameDecoder().feed(cobs_encode(raw) + b"\x00")
    if length != len(payload) or length > MAX_PAYLOAD:
        assert isinstance(r, BadFrame) and r.reason is DropReason.LENGTH
    else:
        assert isinstance(r, Frame) or r.reason is DropReason.PAYLOAD


# ----------------------------------------------------------------------------- C decoder


@pytest.fixture(scope="module")
def c_runner(tmp_path_factory):
    if find_compiler() is None:
        pytest.skip("gcc/cc not installed: cannot build the C reference codec")
    exe = build_runner(tmp_path_factory.mktemp("wil_c"))
    with CRunner(exe) as runner:
        yield runner


def _python_lines(data: bytes) -> list[str]:
    return [canonical(r) for r in FrameDecoder().feed(data)]


@settings(max_examples=300, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.binary(max_size=300))
def test_c_decoder_agrees_with_python_on_random_bytes(c_runner, data):
    assert c_runner.decode(data) == _python_lines(data)


@settings(max_examples=300, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    st.lists(frames, min_size=1, max_size=4),
    st.lists(st.binary(max_size=70), min_size=1, max_size=4),
    st.data(),
)
def test_c_decoder_agrees_with_python_on_frames_garbage_and_bit_flips(c_runner, fs, garbage, data):
    stream = bytearray()
    for (_m, _s, wire), junk in zip(fs, (garbage * len(fs))[: len(fs)], strict=True):
        stream += junk + b"\x00" + wire
    for _ in range(data.draw(st.integers(0, 3))):
        pos = data.draw(st.integers(0, len(stream) - 1))
        stream[pos] ^= 1 << data.draw(st.integers(0, 7))
    lines = c_runner.decode(bytes(stream))
    assert lines == _python_lines(bytes(stream))


@settings(max_examples=300, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(frames)
def test_c_encoder_is_byte_exact_with_python(c_runner, frame):
    msg, seq, wire = frame
    assert c_runner.encode(msg, seq) == wire
    assert c_runner.decode(wire) == _python_lines(wire)


def test_c_decoder_resyncs_after_an_over_long_run(c_runner):
    wire = encode_frame(Intent(Direction.RIGHT, Speed.SLOWER, 5, 77, "nod"), 4)
    lines = c_runner.decode(
        bytes([0x41] * 500) + b"\x00" + wire + bytes(range(1, 100)) + b"\x00" + wire
    )
    assert lines[0] == "ERR length" and lines[1].startswith("OK 1 3 4 2 2 5 77")
    assert lines[2] == "ERR length" and lines[3] == lines[1]
    assert c_runner.decode(encode_frame(Heartbeat(True, 1, 2), 0)[:-1]) == []  # no delimiter yet
