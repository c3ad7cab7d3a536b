"""The softik sketch itself, compiled for the Uno and run in simavr, driven by the host driver.

The harness (``firmware/sim/softik_board_sim.c``) runs the ELF on a simulated ATmega328P, bridges
UART0 to a pseudo-terminal and counts the pulses on each STEP pin with its DIR level, so these
tests compare the steps the motors really got with the positions commanded. Faults are injected
by a proxy pty between host and simulated board. The simulation runs slower than real time on a
loaded machine, so timeouts are generous and moves short. Without the AVR toolchain (and not
root to install it) the tests skip, naming the install command.
"""

from __future__ import annotations

import os
import select
import subprocess
import threading
import time
import tty
from pathlib import Path

import numpy as np
import pytest

from pipeline.rig.board import BoardConfig, open_board
from pipeline.rig.board import protocol as P
from pipeline.rig.board._link import Link
from pipeline.rig.board.faults import FaultInjector, Faults
from pipeline.rig.board.motion import positions_at

ROOT = Path(__file__).resolve().parent.parent
ELF = ROOT / "build" / "firmware" / "softik_board.elf"
SIM = ROOT / "build" / "firmware" / "softik_board_sim"
SPEED, ACCEL = 2000, 8000  # [steps/s], [steps/s²]: short moves keep the simulation quick


@pytest.fixture(scope="module")
def built() -> None:
    """Build the sketch and the harness (make), or skip when the toolchain cannot be had."""
    tool = subprocess.run(
        [str(ROOT / "firmware/tools/avr-toolchain.sh")], capture_output=True, text=True
    )
    if tool.returncode:
        pytest.skip(tool.stderr.strip().splitlines()[-1])
    made = subprocess.run(
        ["make", "--no-print-directory", "-s", "firmware", "firmware-sim"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert made.returncode == 0, made.stdout + made.stderr


class SimBoard:
    """The harness as a subprocess: its pty path and the STEPS lines it prints."""

    def __init__(self) -> None:
        self.proc = subprocess.Popen(
            [str(SIM), str(ELF)], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True
        )
        first = self.proc.stdout.readline().split()
        assert first[:1] == ["PTY"], first
        self.path = first[1]
        self.bursts: list[tuple[int, int, int, int]] = []  # first_us, last_us, c0, c1
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            word, *fields = line.split()
            if word == "STEPS":
                self.bursts.append(tuple(int(f) for f in fields))

    def counts_reach(self, expected: list[int], timeout: float = 30.0) -> tuple[int, ...]:
        """Wait for a burst ending with ``expected`` pulse counts; returns that burst."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.bursts and list(self.bursts[-1][2:]) == expected:
                return self.bursts[-1]
            time.sleep(0.02)
        raise AssertionError(f"pulse counts {self.bursts[-1:]} never reached {expected}")

    def close(self) -> None:
        self.proc.terminate()
        self.proc.wait(timeout=10)
        self.proc.stdout.close()


class FaultyLine:
    """A proxy pty between host and simulated board that damages frames with :class:`Faults`."""

    def __init__(self, board_path: str, faults: Faults) -> None:
        self.faults = FaultInjector(faults)
        self._host, slave = os.openpty()
        tty.setraw(slave)
        self.path = os.ttyname(slave)
        self._slave = slave
        self._board = os.open(board_path, os.O_RDWR | os.O_NOCTTY)
        tty.setraw(self._board)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        partial = {self._host: b"", self._board: b""}
        while not self._stop.is_set():
            ready, _, _ = select.select([self._host, self._board], [], [], 0.02)
            for fd in ready:
                *frames, partial[fd] = (partial[fd] + os.read(fd, 4096)).split(b"\x00")
                for frame in frames:
                    if fd == self._host:
                        out, _ = self.faults.command(frame + b"\x00")
                        os.write(self._board, out)
                    else:
                        out, _ = self.faults.reply(frame + b"\x00")
                        os.write(self._host, out)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        for fd in (self._host, self._slave, self._board):
            os.close(fd)


@pytest.fixture
def sim(built) -> SimBoard:
    board = SimBoard()
    yield board
    board.close()


def _config(port: str) -> BoardConfig:
    return BoardConfig(
        min_steps=[-2000, -2000],
        max_steps=[2000, 2000],
        max_speed=SPEED,
        acceleration=ACCEL,
        backend="port",
        port=port,
        timeout=1.0,  # [s, real time]: the simulation may run at a quarter of real time
        retries=8,
        ready_timeout=20.0,
        poll_interval=0.05,  # few state polls: each faulty poll costs a timeout
    )


def _first_time_at(k: int, n: int) -> float:
    """When motion.py's position of an n-step move first reaches step k [s] (bisection)."""
    v, a = np.array([float(SPEED)]), np.array([float(ACCEL)])
    lo, hi = 0.0, 10.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if positions_at(mid, np.zeros(1), np.array([n]), v, a)[0] >= k:
            hi = mid
        else:
            lo = mid
    return hi


def test_host_driver_moves_the_simulated_uno_and_the_pulses_match(sim):
    """open_board connects and configures the real sketch; each move gives exactly the steps sent."""
    board = open_board(_config(sim.path))
    try:
        assert board.info == P.BoardHello((1, 0), 2)
        assert board.state().positions.tolist() == [0, 0]
        for target in ([150, -100], [-60, 40], [0, 0]):
            board.move_to(np.array(target))
            assert board.wait_settled().tolist() == target
            sim.counts_reach(target)
            assert not board.state().moving
    finally:
        board.close()


def test_step_times_follow_the_trapezoid_of_motion_py(sim):
    """The sketch's step generator spaces a move's pulses as motion.py's profile does (to 1 ms)."""
    board = open_board(_config(sim.path))
    try:
        for n in (60, 700):  # a triangle (no cruise) and a trapezoid (cruise at SPEED)
            start = board.state().positions[0]
            board.move_to(np.array([start + n, 0]))
            board.wait_settled()
            first_us, last_us, _, _ = sim.counts_reach([start + n, 0])
            expected = _first_time_at(n, n) - _first_time_at(1, n)
            measured = (last_us - first_us) * 1e-6
            print(f"{n} steps: pulses span {measured:.6f} s, motion.py {expected:.6f} s")
            assert abs(measured - expected) < 1e-3
    finally:
        board.close()


def test_stop_halts_the_motors_where_the_pulses_ended(sim):
    """stop ends a move part way: the board's counter equals the pulses given, short of the target."""
    board = open_board(_config(sim.path))
    try:
        board.move_to(np.array([1800, 0]))
        deadline = time.monotonic() + 30
        while board.state().positions[0] < 50 and time.monotonic() < deadline:
            time.sleep(0.01)
        board.stop()
        state = board.state()
        assert not state.moving and 50 <= state.positions[0] < 1800
        sim.counts_reach(state.positions.tolist())
    finally:
        board.close()


def test_damaged_and_dropped_frames_cost_retries_not_steps(sim):
    """Through a line that drops and corrupts frames, every move still gives exactly its steps."""
    faults = Faults(drop_reply=0.1, drop_byte=0.05, corrupt_reply=0.05, corrupt_command=0.2, seed=5)
    line = FaultyLine(sim.path, faults)
    board = open_board(_config(line.path))
    try:
        for target in ([120, -80], [-40, 90], [10, 10]):
            board.move_to(np.array(target))
            assert board.wait_settled().tolist() == target
            sim.counts_reach(target)
        assert board.retried > 0
        assert line.faults.injected.get("drop_reply", 0) > 0
        assert line.faults.injected.get("corrupt_command", 0) > 0
    finally:
        board.close()
        line.close()


def test_a_repeated_sequence_number_is_answered_from_the_cache_without_moving(sim):
    """A move_to whose seq repeats the last is not executed: the cached ACK comes back, no pulses."""
    link = Link(sim.path, 115200)
    reader = P.FrameReader()

    def call(seq: int, kind: P.Kind, payload: bytes = b"") -> bytes:
        link.write(P.encode_frame(P.Frame(seq, kind, payload)))
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            for raw in reader.feed(link.read(deadline)):
                frame = P.decode_frame(raw)
                if frame.seq == seq and frame.kind != P.Kind.READY:
                    return P.encode_frame(frame)
        raise AssertionError(f"no reply to seq {seq}")

    try:
        call(1, P.Kind.HELLO)
        motors = [P.MotorSettings(-2000, 2000, SPEED, ACCEL, 0)] * 2
        call(2, P.Kind.CONFIGURE, P.pack_configure(motors))
        ack = call(3, P.Kind.MOVE_TO, P.pack_positions(np.array([100, 0])))
        assert ack == P.encode_frame(P.Frame(3, P.Kind.ACK))
        sim.counts_reach([100, 0])
        bursts = len(sim.bursts)
        again = call(3, P.Kind.MOVE_TO, P.pack_positions(np.array([400, 0])))  # same seq
        assert again == ack
        state = P.unpack_state(P.decode_frame(call(4, P.Kind.STATE)[:-1]).payload)
        assert state.positions.tolist() == [100, 0] and not state.moving
        time.sleep(1.0)
        assert len(sim.bursts) == bursts  # not one pulse since
    finally:
        link.close()
