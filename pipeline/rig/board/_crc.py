"""CRC-16/CCITT-FALSE, the checksum of every frame of the softik serial protocol.

Polynomial 0x1021, initial value 0xFFFF, no reflection, no final XOR; the check value of
``b"123456789"`` is 0x29B1 (Greg Cook's CRC catalogue). The firmware (``firmware/``) computes
the same CRC bit by bit; ``tests/test_board_protocol.py`` checks that its constants match these.
The work is done by :func:`binascii.crc_hqx`, the standard library's C implementation.
"""

from __future__ import annotations

import binascii

__all__ = ["CRC16_POLY", "CRC16_INIT", "crc16"]

CRC16_POLY = 0x1021
CRC16_INIT = 0xFFFF


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data``, an int in [0, 0xFFFF]."""
    return binascii.crc_hqx(data, CRC16_INIT)
