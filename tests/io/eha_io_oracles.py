"""Independent oracles for the I/O tests: little-endian bit packing and a bitwise CRC-8."""

from __future__ import annotations


def crc8_sae_j1850(data: bytes) -> int:
    """Bitwise CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF), written out as the oracle."""
    crc = 0xFF
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc ^ 0xFF


def pack_le(length: int, fields: list[tuple[int, int, int]]) -> bytes:
    """Pack (start bit, bit length, raw unsigned value) little-endian into ``length`` bytes."""
    acc = 0
    for start, n, raw in fields:
        assert 0 <= raw < (1 << n)
        acc |= raw << start
    return acc.to_bytes(length, "little")


