"""Codec of the serial protocol: CRC, COBS, every message type, the shipped vectors (docs/PROTOCOL.md)."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_link_strategies import messages

from wheelintent.firmware_link.cobs import CobsError, cobs_decode, cobs_encode
from wheelintent.firmware_link.codec import (
    BadFrame,
    DropReason,
    Frame,
    FrameDecoder,
    PayloadError,
    decode_frame,
    encode_frame,
)
from wheelintent.firmware_link.crc import CHECK, crc16, crc16_bitwise
from wheelintent.firmware_link.messages import (
    HOST_TYPES,
    MAX_ENCODED,
    MCU_TYPES,
    Config,
    Direction,
    Heartbeat,
    Intent,
    Nack,
    NackReason,
    Speed,
    Stop,
)
from wheelintent.firmware_link.vectors import (
    VECTORS_PATH,
    build_vectors,
    load_vectors,
    message_from_fields,
)


def test_crc_check_value_of_both_implementations():
    assert crc16(b"123456789") == CHECK == 0x29B1
    assert crc16_bitwise(b"123456789") == 0x29B1
    assert crc16(b"") == 0xFFFF


@given(st.binary(max_size=300))
def test_crc_table_free_version_agrees_with_stdlib(data):
    assert crc16(data) == crc16_bitwise(data)


@given(st.binary(max_size=1200))
def test_cobs_round_trip_and_no_zero_bytes(data):
    enc = cobs_encode(data)
    assert 0 not in enc
    assert len(enc) <= len(data) + len(data) // 254 + 1
    assert cobs_decode(enc) == data


def test_cobs_canonical_edge_cases():
    assert cobs_encode(b"") == b"\x01"
    assert cobs_encode(b"\x00") == b"\x01\x01"
    assert cobs_encode(b"\x11\x22\x00\x33") == b"\x03\x11\x22\x02\x33"
    run = bytes(range(1, 255))  # 254 non-zero bytes: one full block, no trailing empty block
    assert cobs_encode(run) == b"\xff" + run
    assert cobs_decode(b"\xff" + run + b"\x01") == run  # the non-canonical form is accepted too
    with pytest.raises(CobsError):
        cobs_decode(b"\x05\x01\x02")
    with pytest.raises(CobsError):
        cobs_decode(b"\x03\x01\x00")


@settings(max_examples=300)
@given(messages(), st.integers(0, 255))
def test_every_message_round_trips(msg, seq):
    wire = encode_frame(msg, seq)
    assert wire.endswith(b"\x00") and 0 not in wire[:-1]
    assert len(wire) <= MAX_ENCODED + 1
    result = decode_frame(wire[:-1])
    assert isinstance(result, Frame), result
    assert (result.msg, result.seq, result.version) == (msg, seq, 1)


@settings(max_examples=100)
@given(st.lists(st.tuples(messages(), st.integers(0, 255)), min_size=1, max_size=8), st.data())
def test_stream_decoder_is_independent_of_chunking(items, data):
    wire = b"".join(encode_frame(m, s) for m, s in items)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(wire)), max_size=10)))
    dec = FrameDecoder()
    got = []
    prev = 0
    for cut in [*cuts, len(wire)]:
        got += dec.feed(wire[prev:cut])
        prev = cut
    assert [(f.msg, f.seq) for f in got] == items


def test_direction_filter_rejects_the_other_sides_types():
    hb = encode_frame(Heartbeat(True, 3000, 5), 1)
    assert isinstance(decode_frame(hb[:-1], accept=HOST_TYPES), Frame)
    bad = decode_frame(hb[:-1], accept=MCU_TYPES)
    assert isinstance(bad, BadFrame) and bad.reason is DropReason.TYPE and bad.seq == 1


@pytest.mark.parametrize(
    "msg, field",
    [
        (Intent(Direction.LEFT, Speed.KEEP, 10001, 0), "confidence_e4"),
        (Intent(Direction.LEFT, Speed.KEEP, 1, 0, "é"), "motion_class"),
        (Intent(Direction.LEFT, Speed.KEEP, 1, 0, "x" * 17), "motion_class"),
        (Intent(Direction.LEFT, Speed.KEEP, 1, 0, "tab\there"), "motion_class"),
        (Config(watchdog_ms=501), "watchdog_ms"),
        (Config(max_level=0), "max_level"),
        (Config(decel_pm_s=3000, stop_decel_pm_s=2000), "stop_decel_pm_s"),
        (Heartbeat(True, 70000, 0), "Heartbeat"),
    ],
)
def test_encoder_refuses_out_of_range_fields_naming_them(msg, field):
    with pytest.raises(PayloadError, match=field):
        encode_frame(msg, 0)


def test_encoder_refuses_bad_seq_and_unknown_nack_reason():
    with pytest.raises(PayloadError, match="seq"):
        encode_frame(Stop(), 256)
    with pytest.raises(PayloadError, match="reason"):
        encode_frame(Nack(1, 3, 99), 0)  # type: ignore[arg-type]
    assert (
        decode_frame(encode_frame(Nack(1, 3, NackReason.STALE), 0)[:-1]).msg.reason
        is NackReason.STALE
    )


def test_stop_reason_is_cut_on_a_character_boundary():
    wire = encode_frame(Stop("é" * 40), 0)  # 80 bytes of UTF-8: cut to <= 48 whole characters
    msg = decode_frame(wire[:-1]).msg
    assert msg.reason == "é" * 24


def test_shipped_vectors_file_is_current():
    assert load_vectors() == json.loads(json.dumps(build_vectors())), (
        f"{VECTORS_PATH} is out of date: run python -m wheelintent.firmware_link.vectors"
    )


def test_every_valid_vector_decodes_to_its_fields_and_re_encodes_byte_exact():
    vectors = load_vectors()
    assert int(vectors["crc"]["check"], 16) == crc16(vectors["crc"]["check_input"].encode())
    types = set()
    for vec in vectors["valid"]:
        wire = bytes.fromhex(vec["hex"])
        msg = message_from_fields(vec["type"], vec["fields"])
        types.add(msg.TYPE)
        assert encode_frame(msg, vec["seq"], vec["version"]) == wire, vec["name"]
        [frame] = FrameDecoder().feed(wire)
        assert isinstance(frame, Frame) and frame.msg == msg and frame.seq == vec["seq"], vec[
            "name"
        ]
    assert types == HOST_TYPES | MCU_TYPES


def test_every_invalid_vector_is_dropped_with_its_reason():
    for vec in load_vectors()["invalid"]:
        results = FrameDecoder().feed(bytes.fromhex(vec["hex"]))
        assert len(results) == 1 and isinstance(results[0], BadFrame), vec["name"]
        assert results[0].reason.value == vec["error"], (vec["name"], results[0])


def test_over_long_run_fed_byte_by_byte_is_one_length_error_then_resync():
    dec = FrameDecoder()
    out = []
    for b in bytes([0x55] * 200) + b"\x00" + encode_frame(Stop("x"), 9):
        out += dec.feed(bytes([b]))
    assert [type(r).__name__ for r in out] == ["BadFrame", "Frame"]
    assert out[0].reason is DropReason.LENGTH and out[1].msg == Stop("x")
