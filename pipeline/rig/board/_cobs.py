"""Consistent Overhead Byte Stuffing: frames without zero bytes, so 0x00 can delimit them.

Cheshire and Baker, "Consistent Overhead Byte Stuffing", IEEE/ACM Trans. Networking 7(2), 1999.
Each block starts with a code byte: the distance to the next zero (or 0xFF for a full block of
254 non-zero bytes, which implies no zero). Encoding adds at most one byte per 254.
"""

from __future__ import annotations

__all__ = ["cobs_encode", "cobs_decode", "CobsError"]


class CobsError(ValueError):
    """The bytes are not a valid COBS encoding."""


def cobs_encode(data: bytes) -> bytes:
    """Encode ``data``; the result holds no zero byte (the caller appends the 0x00 delimiter)."""
    out = bytearray()
    block = bytearray()
    for byte in data:
        if byte == 0:
            out.append(len(block) + 1)
            out += block
            block.clear()
        else:
            block.append(byte)
            if len(block) == 254:
                out.append(255)
                out += block
                block.clear()
    out.append(len(block) + 1)
    out += block
    return bytes(out)


def cobs_decode(data: bytes) -> bytes:
    """Decode one COBS frame (without its delimiter).

    Raises:
        CobsError: A zero byte inside the frame, or a code byte pointing past its end.
    """
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        if code == 0:
            raise CobsError(f"zero byte at offset {i} inside a COBS frame")
        end = i + code
        if end > n:
            raise CobsError(
                f"COBS block at offset {i} runs past the end of the frame ({code} > {n - i})"
            )
        block = data[i + 1 : end]
        if 0 in block:
            raise CobsError(f"zero byte inside a COBS block starting at offset {i}")
        out += block
        i = end
        if code < 255 and i < n:
            out.append(0)
    return bytes(out)
