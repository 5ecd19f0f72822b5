"""CRC-16/IBM-3740 (a.k.a. CRC-16/CCITT-FALSE), the frame check of docs/PROTOCOL.md section 2."""

from __future__ import annotations

import binascii

#: Parameters of the variant, as named in the CRC catalogue (reveng).
POLY = 0x1021
INIT = 0xFFFF
XOROUT = 0x0000
#: CRC of the ASCII bytes "123456789".
CHECK = 0x29B1


def crc16(data: bytes | bytearray | memoryview, crc: int = INIT) -> int:
    """CRC-16/IBM-3740 of ``data`` (PROTOCOL.md section 2); stdlib C speed via ``binascii.crc_hqx``."""
    return binascii.crc_hqx(data, crc)


def crc16_bitwise(data: bytes | bytearray | memoryview, crc: int = INIT) -> int:
    """Reference bit-by-bit CRC-16/IBM-3740 (poly 0x1021, MSB first, no reflection, xorout 0)."""
    for byte in bytes(data):
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ POLY) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc ^ XOROUT
