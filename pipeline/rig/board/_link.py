"""The serial line under both host drivers: pyserial, with our errors and deadlines."""

from __future__ import annotations

import time

import serial

from pipeline.errors import SerialError

__all__ = ["Link"]


class Link:
    """An open serial port read against deadlines.

    Args:
        path: Device path (``/dev/ttyACM0``, or a virtual board's ``/dev/pts/N``).
        baud: Line speed [bit/s].

    Raises:
        SerialError: The port does not exist or cannot be opened.
    """

    def __init__(self, path: str, baud: int) -> None:
        self.path = path
        self.baud = baud
        self._port = self._open()

    def _open(self) -> serial.Serial:
        try:
            return serial.Serial(self.path, self.baud, timeout=0.0, write_timeout=2.0)
        except (serial.SerialException, OSError, ValueError) as e:
            raise SerialError(
                f"cannot open serial port {self.path!r}: {e}; check [serial] port and that the board is plugged in"
            ) from e

    def reopen(self) -> None:
        """Close and open the port again (an Arduino resets when its port is opened)."""
        self._port.close()
        self._port = self._open()

    def write(self, data: bytes) -> None:
        """Send ``data`` (whole)."""
        try:
            self._port.write(data)
            self._port.flush()
        except (serial.SerialException, OSError) as e:
            raise SerialError(
                f"writing to {self.path} failed: {e}; the board was unplugged or reset"
            ) from e

    def read(self, deadline: float) -> bytes:
        """Bytes that arrive before ``deadline`` (``time.monotonic()``); empty on timeout."""
        try:
            while True:
                left = deadline - time.monotonic()
                if left <= 0:
                    return b""
                self._port.timeout = min(left, 0.05)
                data = self._port.read(max(1, self._port.in_waiting))
                if data:
                    return data
        except (serial.SerialException, OSError) as e:
            raise SerialError(
                f"reading from {self.path} failed: {e}; the board was unplugged or reset"
            ) from e

    def discard_input(self) -> None:
        """Drop whatever has arrived and not been read."""
        try:
            self._port.reset_input_buffer()
        except (serial.SerialException, OSError) as e:
            raise SerialError(f"{self.path}: {e}") from e

    def close(self) -> None:
        """Close the port (idempotent)."""
        self._port.close()
