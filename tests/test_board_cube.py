"""The learning-cube firmware's three sketches, emulated byte for byte, against the original host.

``OriginalHost`` is the seed system's ``MotorControl`` class (``erleben/pySoRo``,
``DataAcquisition/MotorControl/api.py``) as written: pyserial at 9600 baud with no timeout,
a pause after opening, the byte ``5``, JSON objects with no line end, replies read with
``readline`` after busy-waiting for input. Only the port and the pause are parameters (the
virtual board's clock runs ``TIME_SCALE`` times faster than real time).
"""

from __future__ import annotations

import contextlib
import json
import time
from collections.abc import Iterator

import numpy as np
import pytest
import serial

from pipeline.config.board import serial_config
from pipeline.errors import BoardTimeoutError, ConfigError, ProtocolError
from pipeline.rig.board import BoardConfig, Faults, VirtualBoard, open_board
from pipeline.rig.board._arduinojson import JsonBuffer, as_int, parse

TIME_SCALE = 200.0  # simulated seconds per real second: the 1 s stream timeout is 5 ms
VARIANTS = {"2M": 2, "3M": 3, "3M_path": 3}  # variant: motors


class OriginalHost:
    """MotorControl's establishConnection, uploadConfig, sanityCheck and nextPos, verbatim in effect."""

    def __init__(self, portname: str, num_boards: int, boot_sleep: float) -> None:
        self.portname, self.num_boards, self.boot_sleep = portname, num_boards, boot_sleep
        self.board_io: serial.Serial | None = None

    def _reply(self) -> str:
        while self.board_io.in_waiting == 0:
            pass
        return self.board_io.readline().decode("utf-8")

    def setup(self) -> None:
        self.board_io = serial.Serial(self.portname, 9600)
        time.sleep(self.boot_sleep)
        self.board_io.write(b"5")
        assert self._reply() == "Connected!\r\n"
        self.board_io.write(json.dumps({"num_boards": self.num_boards}).encode("utf-8"))
        assert self._reply() == "Received!\r\n"
        assert self._reply() != "0\r\n", "Motor config failed. Check hardware setup"

    def send(self, message: dict) -> str:
        self.board_io.write(json.dumps(message).encode("utf-8"))
        return self._reply()

    def close(self) -> None:
        self.board_io.close()


def _board(variant: str, n: int | None = None, **kw) -> VirtualBoard:
    return VirtualBoard(
        VARIANTS[variant] if n is None else n,
        protocol="learning-cube",
        max_speed=300,
        acceleration=150,
        time_scale=TIME_SCALE,
        boot_delay=0.5,
        cube_firmware=variant,
        **kw,
    )


def _config(variant: str, **kw) -> BoardConfig:
    n = VARIANTS[variant]
    base = dict(
        min_steps=[-2000] * n,
        max_steps=[2000] * n,
        protocol="learning-cube",
        cube_firmware=variant,
        boot_wait=0.02,
        ready_timeout=1.0,
    )
    base.update(kw)
    return BoardConfig(**base)


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_the_original_host_drives_every_variant(variant):
    """MotorControl's handshake, config and moves get the original answers; motors end where sent."""
    n = VARIANTS[variant]
    rng = np.random.default_rng(1)
    with _board(variant) as vb:
        host = OriginalHost(vb.path, n, boot_sleep=0.02)
        host.setup()
        for _ in range(4):
            target = rng.integers(-400, 400, n).tolist()
            assert host.send({"position": target}) == "1\r\n"
            assert vb.physical_positions().tolist() == target
        host.close()
        assert vb.firmware.moves == 4


@contextlib.contextmanager
def _connected(variant: str) -> Iterator[tuple[VirtualBoard, serial.Serial]]:
    """A virtual board and a raw port to it, past the handshake."""
    with _board(variant) as vb, serial.Serial(vb.path, 9600, timeout=2) as port:
        time.sleep(0.02)  # the board boots (the original host waits 2 s)
        port.write(b"5")
        assert port.readline() == b"Connected!\r\n"
        yield vb, port


def test_the_original_host_in_real_time_against_a_default_virtual_board():
    """MotorControl, its 2 s sleep included, against VirtualBoard(2, protocol="learning-cube")."""
    with VirtualBoard(2, protocol="learning-cube") as vb:
        host = OriginalHost(vb.path, 2, boot_sleep=2.0)
        host.setup()
        assert host.send({"position": [10, 20]}) == "1\r\n"  # 0.73 s at 150 steps/s²
        assert vb.physical_positions().tolist() == [10, 20]
        host.close()


def test_a_trailing_newline_and_a_late_command_give_the_spurious_zero():
    """The byte after the brace starts a parse that times out: a late command is answered 0, then 1."""
    with _connected("2M") as (vb, port):
        port.write(b'{"num_boards": 2}\n')
        assert [port.readline(), port.readline()] == [b"Received!\r\n", b"1\r\n"]
        time.sleep(10 / TIME_SCALE)  # 10 s: the '\n' parse waits 4 times 1 s, then fails
        port.write(b'{"position": [120, 340]}\n')
        assert port.readline() == b"0\r\n"  # the host takes this for the move's reply
        assert port.readline() == b"1\r\n"  # the move's own, one command late
        assert vb.physical_positions().tolist() == [120, 340]


def test_cube_board_is_immune_to_late_commands():
    """CubeBoard writes no line end and drains stale input, so long pauses never shift its replies."""
    with _board("2M") as vb:
        board = open_board(_config("2M"), vb.path)
        try:
            for target in ([120, 340], [-50, 10], [300, -300]):
                time.sleep(10 / TIME_SCALE)  # 10 s on the board's clock between commands
                board.move_to(np.array(target))
                assert vb.physical_positions().tolist() == target
            assert board.retried == 0
            assert bytes(vb.firmware.received).count(b"\n") == 0
        finally:
            board.close()


def test_a_second_five_is_parsed_as_the_configuration():
    """After Connected! the next input is the configuration: a second 5 gets 'Could not read json!'."""
    with _connected("2M") as (vb, port):
        port.write(b"5")
        assert port.readline() == b"Could not read json!\r\n"
        assert port.readline() == b"1\r\n"  # NUM_BOARDS stays 0: nothing to check, nothing moves
        port.write(b'{"position": [5, 5]}')
        assert port.readline() == b"1\r\n"
        assert vb.physical_positions().tolist() == [0, 0]


@pytest.mark.parametrize("variant, waypoints", [("2M", 2), ("3M", 1)])
def test_a_path_sends_2m_and_3m_to_zero(variant, waypoints):
    """2M and 3M read root["position"][bd] of a path message as 0: every motor goes home, answer 1."""
    n = VARIANTS[variant]
    with _board(variant) as vb:
        host = OriginalHost(vb.path, n, boot_sleep=0.02)
        host.setup()
        assert host.send({"position": [100] * n}) == "1\r\n"
        # the longest paths that fit their 100-byte buffer: 91 and 68 bytes of nodes and text
        assert host.send({"path": [[10] * n] * waypoints}) == "1\r\n"
        assert vb.physical_positions().tolist() == [0] * n
        host.close()


def test_3m_path_visits_waypoints_and_refuses_other_keys():
    """3M_path moves through each waypoint with one 1 at the end, and answers 0 to other objects."""
    with _board("3M_path") as vb:
        host = OriginalHost(vb.path, 3, boot_sleep=0.02)
        host.setup()
        path = [[100, 0, -50], [200, 50, 0], [-20, 10, 30], [5, 6, 7], [-100, -200, 300]]
        assert len(json.dumps({"path": path})) > 63  # longer than the serial receive buffer
        assert host.send({"path": path}) == "1\r\n"
        assert vb.physical_positions().tolist() == path[-1]
        assert vb.firmware.moves == 5
        host.board_io.write(json.dumps({"position": [1500, 1500, 1500]}).encode())
        host.board_io.write(b'{"position": [1, 2, 3]' + b" " * 80 + b"}")  # during the move
        assert host._reply() == "1\r\n"
        time.sleep(10 / TIME_SCALE)  # 63 bytes were kept, the brace lost: that parse times out
        assert host._reply() == "0\r\n"
        assert vb.physical_positions().tolist() == [1500] * 3
        assert host.send({"speed": 5}) == "0\r\n"
        assert host.send({"position": [1, 2]}) == "1\r\n"  # the missing third reads 0
        assert vb.physical_positions().tolist() == [1, 2, 0]
        host.close()


def test_missing_entries_read_as_zero_and_numbers_as_16_bit_ints():
    """A short position list moves the rest to 0; a number is read as the AVR's 16-bit int."""
    with _board("2M") as vb:
        host = OriginalHost(vb.path, 2, boot_sleep=0.02)
        host.setup()
        assert host.send({"position": [70]}) == "1\r\n"
        assert vb.physical_positions().tolist() == [70, 0]
        assert host.send({"position": [65536 + 30, 1.9]}) == "1\r\n"
        assert vb.physical_positions().tolist() == [30, 1]
        host.close()


def test_the_2m_parse_buffer_fills_on_a_long_path():
    """2M's 100-byte buffer overflows on a 3-waypoint path: the parse stops, the rest is parsed as more input."""
    with _board("2M") as vb:
        host = OriginalHost(vb.path, 2, boot_sleep=0.02)
        host.setup()
        reply = host.send({"path": [[10, 20], [30, 40], [50, 60]]})
        assert reply == "0\r\n"
        assert [host._reply(), host._reply()] == ["0\r\n"] * 2  # ']' and '}' left over
        time.sleep(20 / TIME_SCALE)
        assert host.board_io.in_waiting == 0 and vb.firmware.moves == 0
        host.close()


def test_parser_consumes_nothing_after_the_closing_brace():
    """The ArduinoJson model stops at the brace: the next byte stays in the stream."""
    data = iter(b' {"a": [1, -2, "x"], b: true}Z')
    gen = parse(JsonBuffer(100))
    timeout = next(gen)
    try:
        while True:
            timeout = gen.send(next(data))
    except StopIteration as done:
        value = done.value
    assert timeout == 1.0 and value == {"a": ["1", "-2", "x"], "b": "true"}
    assert next(data) == ord("Z")
    assert [as_int(v) for v in ("1", "-2", "x", "40000", "t", None)] == [1, -2, 0, -25536, 1, 0]


def test_cube_board_refuses_what_the_firmware_cannot_do():
    """Speeds other than the firmware's, paths on 2M, and a rig of the wrong size are refused in one line."""
    with pytest.raises(ConfigError, match="max_speed 2000 is not the learning-cube firmware's 300"):
        _config("2M", max_speed=2000)
    with pytest.raises(ConfigError, match="acceleration 8000 is not .* 150"):
        _config("2M", acceleration=8000)
    with pytest.raises(ConfigError, match="'3M' drives 3 motors, the rig has 2"):
        BoardConfig(
            min_steps=[0, 0], max_steps=[9, 9], protocol="learning-cube", cube_firmware="3M"
        )
    assert _config("2M").max_speed.tolist() == [300, 300]
    table = {"protocol": "learning-cube", "cube_firmware": "3M_path"}
    assert serial_config(table, [0] * 3, [9] * 3).acceleration.tolist() == [150] * 3
    with _board("2M") as vb:
        board = open_board(_config("2M"), vb.path)
        with pytest.raises(
            ConfigError, match="move_path needs .* 3M_path.* 2M has no path command"
        ):
            board.move_path(np.array([[1, 2], [3, 4]]))
        board.close()


def test_cube_board_moves_a_path_on_3m_path():
    """move_path sends one path message to 3M_path and returns at its single 1."""
    with _board("3M_path") as vb:
        board = open_board(_config("3M_path"), vb.path)
        board.move_path(np.array([[50, 0, 0], [0, 60, -70]]))
        assert vb.physical_positions().tolist() == [0, 60, -70]
        assert board.wait_settled().tolist() == [0, 60, -70]
        board.close()


def test_lost_connected_reopens_the_port_instead_of_a_second_five():
    """If Connected! does not come, CubeBoard re-opens the port and sends 5 once per open."""
    with _board("2M") as vb:
        vb.firmware.reset(vb.sim_time() + 1e6)  # booting for ever: every byte is lost
        with pytest.raises(BoardTimeoutError, match="twice \\(the port was re-opened once\\)"):
            open_board(_config("2M", ready_timeout=0.2), vb.path)
        assert vb.faults.commands == 2  # one b'5' per open, nothing else


def test_silent_board_times_out_after_the_move_length():
    """A lost reply is a timeout sized from the move at 300 steps/s, naming what was sent."""
    with _board("2M", faults=Faults(die_at=3)) as vb:  # 5, config, then silence
        board = open_board(_config("2M"), vb.path)
        t0 = time.monotonic()
        with pytest.raises(BoardTimeoutError, match=r"no answer to '\{\"position\": \[40, 0\]\}'"):
            board.move_to(np.array([40, 0]))
        waited = time.monotonic() - t0
        assert 1.25 * 2 * np.sqrt(40 / 150) < waited < 60  # the move's time, not move_timeout
        board.close()


def test_unexpected_answers_name_what_was_sent_and_what_came(monkeypatch):
    """A board answering something else gets one line with the command and the answer."""
    with _board("2M") as vb:
        board = open_board(_config("2M"), vb.path)
        fw = vb.firmware
        monkeypatch.setattr(fw, "_say", lambda text: fw._emit(b"ERR\r\n", fw._clock))
        with pytest.raises(ProtocolError, match=r"answered 'ERR' to '\{\"position\": \[6, 6\]\}'"):
            board.move_to(np.array([6, 6]))
        board.close()
