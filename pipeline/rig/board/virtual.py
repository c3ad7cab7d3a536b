"""The virtual motor board: emulated firmware behind a pseudo-terminal, opened like a real port.

:class:`VirtualBoard` opens a pty pair (``os.openpty``) and runs the firmware of
:mod:`pipeline.rig.board._firmware` in a thread on the master side. The host opens
:attr:`VirtualBoard.path` (``/dev/pts/N``) with pyserial exactly as it would ``/dev/ttyACM0``.
The board boots when powered on (:meth:`VirtualBoard.start`) and announces itself after a boot
delay, as an Arduino does after the reset that opening its port causes, repeating the
announcement until the host's first frame arrives. (A pty gives no reliable signal when its
slave side is opened, so the emulation boots at power-on rather than at open; the repeats make
the host see it whenever it opens the port.)

Time on the board is simulated: ``time_scale`` simulated seconds pass per real second, so a
sweep of slow stepper moves runs in a fraction of the time. Faults (:mod:`.faults`) are injected
on the line. The finger of the virtual rig is solved at :meth:`VirtualBoard.physical_positions`.
"""

from __future__ import annotations

import contextlib
import os
import select
import threading
import time
import tty

import numpy as np

from pipeline.errors import ConfigError
from pipeline.rig.board._cube_firmware import CUBE_ACCEL, CUBE_SPEED, CUBE_VARIANTS, CubeFirmware
from pipeline.rig.board._firmware import SOFTIK_ACCEL, SOFTIK_SPEED, Firmware, SoftikFirmware
from pipeline.rig.board.faults import FaultInjector, Faults

__all__ = ["VirtualBoard"]


class VirtualBoard:
    """An emulated motor board on a pseudo-terminal.

    Args:
        n_motors: Motors on the board.
        protocol: ``"softik"`` or ``"learning-cube"``.
        max_speed: Power-on cruise speed [steps/s], shape (P,) or scalar; None: the
            firmware's (800 for the softik sketch, 300 for the learning-cube sketches).
        acceleration: Power-on acceleration [steps/s²], shape (P,) or scalar; None: the
            firmware's (4000 softik, 150 learning-cube).
        time_scale: Simulated seconds per real second (1 = real time).
        boot_delay: Simulated time from reset to ready [s].
        faults: Faults to inject on the line.
        cube_firmware: Which learning-cube sketch runs (``"2M"``, ``"3M"``, ``"3M_path"``;
            :mod:`._cube_firmware`), for ``protocol="learning-cube"``.
    """

    def __init__(
        self,
        n_motors: int,
        protocol: str = "softik",
        max_speed: object = None,
        acceleration: object = None,
        time_scale: float = 1.0,
        boot_delay: float = 0.5,
        faults: Faults | None = None,
        cube_firmware: str = "2M",
    ) -> None:
        if not time_scale > 0 or n_motors < 1:
            raise ConfigError(
                f"virtual board needs time_scale > 0 and n_motors >= 1, got {time_scale}, {n_motors}"
            )
        cube = protocol == "learning-cube"
        if max_speed is None:
            max_speed = CUBE_SPEED if cube else SOFTIK_SPEED
        if acceleration is None:
            acceleration = CUBE_ACCEL if cube else SOFTIK_ACCEL
        speed = np.broadcast_to(np.asarray(max_speed, float), (n_motors,))
        accel = np.broadcast_to(np.asarray(acceleration, float), (n_motors,))
        if protocol not in ("softik", "learning-cube"):
            raise ConfigError(
                f"virtual board protocol must be 'softik' or 'learning-cube', got {protocol!r}"
            )
        if cube_firmware not in CUBE_VARIANTS:
            raise ConfigError(
                f"virtual board cube_firmware must be one of {list(CUBE_VARIANTS)}, got {cube_firmware!r}"
            )
        self.firmware: Firmware = (
            SoftikFirmware(n_motors, speed, accel, boot_delay)
            if protocol == "softik"
            else CubeFirmware(n_motors, speed, accel, boot_delay, cube_firmware)
        )
        self.faults = FaultInjector(faults or Faults())
        self.time_scale = float(time_scale)
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no line editing: bytes pass as on a USB serial port
        self.path = os.ttyname(self._slave)
        os.set_blocking(self._master, False)  # a full pty drops bytes instead of blocking the board
        self._t0 = time.monotonic()
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._run, name=f"virtual-board {self.path}", daemon=True
        )
        self.dead = False

    def __enter__(self) -> VirtualBoard:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def start(self) -> None:
        """Power the board on (start the emulation thread)."""
        self._thread.start()

    def close(self) -> None:
        """Power off: stop the thread and close the pseudo-terminal."""
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5)
        for fd in (self._master, self._slave):
            if fd >= 0:
                os.close(fd)
        self._master = self._slave = -1

    def sim_time(self) -> float:
        """Simulated time since power-on [s]."""
        return (time.monotonic() - self._t0) * self.time_scale

    def physical_positions(self) -> np.ndarray:
        """Where the motors physically are now [steps], shape (P,)."""
        return self.firmware.physical_positions(self.sim_time())

    def _run(self) -> None:
        pending: list[tuple[float, bytes]] = []  # (real time, bytes) of delayed replies
        while not self._stop.is_set():
            wait = 0.002
            nxt = self.firmware.next_due()
            if nxt is not None:
                wait = min(wait, max(0.0, (nxt - self.sim_time()) / self.time_scale))
            data = b""
            if select.select([self._master], [], [], wait)[0]:
                with contextlib.suppress(BlockingIOError):
                    data = os.read(self._master, 4096)
            if data and not self.dead:
                data, action = self.faults.command(data)
                if action == "dead":
                    self.dead = True
                elif action == "reset":
                    self.firmware.reset(self.sim_time())
                elif data:
                    self.firmware.receive(data, self.sim_time())
            if self.dead:
                continue
            now_real = time.monotonic()
            for reply in self.firmware.due(self.sim_time()):
                out, delay = self.faults.reply(reply)
                if out:  # a held-back reply stalls the ones behind it: a serial line never reorders
                    pending.append((max(now_real + delay, pending[-1][0] if pending else 0.0), out))
            keep = []
            for at, out in pending:
                if at <= now_real:
                    self._write(out)
                else:
                    keep.append((at, out))
            pending = keep

    def _write(self, data: bytes) -> None:
        try:
            os.write(self._master, data)
        except BlockingIOError:
            pass  # the pty's buffer is full (nobody reads): the bytes are lost, as on a wire
