"""The host drivers against the virtual board on a pseudo-terminal, with faults on the line."""

from __future__ import annotations

import os

import numpy as np
import pytest

from pipeline.config.board import serial_config
from pipeline.errors import BoardTimeoutError, MotorLimitError, SerialError
from pipeline.rig.board import BoardConfig, Faults, VirtualBoard, open_board

LIMITS = ([-500, -500], [1500, 1500])


def _config(**kw) -> BoardConfig:
    base = dict(
        min_steps=LIMITS[0],
        max_steps=LIMITS[1],
        timeout=0.08,  # generous for a loaded machine; dropped replies cost one timeout each
        retries=8,
    )
    if kw.get("protocol", "softik") == "softik":
        base.update(max_speed=800, acceleration=4000)
    else:
        base.update(boot_wait=0.02)  # the firmware fixes speed and acceleration
    base.update(kw)
    return BoardConfig(**base)


def _board(
    faults: Faults | None = None, protocol: str = "softik", n: int = 2, cube_firmware: str = "2M"
) -> VirtualBoard:
    speed, accel = (800, 4000) if protocol == "softik" else (300, 150)
    return VirtualBoard(
        n,
        protocol=protocol,
        max_speed=speed,
        acceleration=accel,
        time_scale=100.0,
        boot_delay=0.5,
        faults=faults,
        cube_firmware=cube_firmware,
    )


@pytest.mark.parametrize("protocol", ["softik", "learning-cube"])
def test_moves_arrive_on_target_over_a_pty(protocol):
    """Both protocols move the virtual motors to the commanded positions, opened by device path."""
    with _board(protocol=protocol) as vb:
        assert os.path.realpath(vb.path).startswith("/dev/pts/")
        board = open_board(_config(protocol=protocol), vb.path)
        try:
            for target in ([1500, -500], [0, 1200], [3, 4]):
                board.move_to(np.array(target))
                assert board.wait_settled().tolist() == target
                assert vb.physical_positions().tolist() == target
        finally:
            board.close()
        assert vb.firmware.moves == 3


def test_faults_never_execute_a_move_twice():
    """Dropped, damaged and late frames are retried until each move has executed exactly once."""
    faults = Faults(
        drop_reply=0.15,
        drop_byte=0.1,
        corrupt_reply=0.1,
        corrupt_command=0.15,
        delay_reply=0.05,
        delay=0.05,
        seed=3,
    )
    rng = np.random.default_rng(0)
    with _board(faults) as vb:
        board = open_board(_config(), vb.path)
        targets = rng.integers(-500, 1501, (25, 2))
        for target in targets:
            board.move_to(target)
            assert board.wait_settled().tolist() == target.tolist()
        board.close()
        assert vb.firmware.moves == len(targets)
        assert board.retried > 0 and sum(vb.faults.injected.values()) > 20


def test_out_of_limit_move_sends_nothing():
    """A position outside the limits raises MotorLimitError before any byte reaches the board."""
    with _board() as vb:
        board = open_board(_config(), vb.path)
        sent = vb.faults.commands
        with pytest.raises(MotorLimitError, match="motor 1 position 1501 is outside"):
            board.move_to(np.array([0, 1501]))
        with pytest.raises(MotorLimitError, match="whole steps"):
            board.move_to(np.array([0.5, 0]))
        assert vb.faults.commands == sent and vb.firmware.moves == 0
        board.close()


def test_reset_while_standing_is_survived():
    """A reset while the motors stand still is recovered: configuration restored, moves go on."""
    with _board(
        Faults(reset_at=(3,))
    ) as vb:  # commands: hello, state, configure (lost to the reset)
        board = open_board(_config(), vb.path)
        board.move_to(np.array([800, 200]))
        assert board.wait_settled().tolist() == [800, 200]
        assert vb.physical_positions().tolist() == [800, 200] and board.resets == 1
        board.close()


def test_reset_during_a_move_is_a_clear_error():
    """A reset while moving loses the stepper positions: SerialError telling the user to home and resume."""
    with _board(Faults(reset_at=(5,))) as vb:
        board = open_board(_config(), vb.path)
        board.move_to(np.array([1500, 0]))
        with pytest.raises(SerialError, match="reset during a move"):
            board.wait_settled()
        board.close()


def test_dead_board_times_out_clearly():
    """A board that stops answering raises BoardTimeoutError naming the port and the command."""
    with _board(Faults(die_at=5)) as vb:
        board = open_board(_config(retries=2), vb.path)
        board.move_to(np.array([10, 10]))
        with pytest.raises(
            BoardTimeoutError, match=rf"{vb.path} did not answer STATE \(3 attempts"
        ):
            board.wait_settled()
        board.close()


def test_no_board_at_all_times_out_at_connect():
    """Opening a port where nothing answers fails after the ready timeout, not forever."""
    with (
        _board(Faults(die_at=1)) as vb,
        pytest.raises(BoardTimeoutError, match="did not answer HELLO"),
    ):
        open_board(_config(retries=1, ready_timeout=0.05), vb.path)


def test_missing_port_is_a_serial_error():
    """A port that does not exist names itself and the fix."""
    with pytest.raises(SerialError, match="cannot open serial port '/dev/does-not-exist'"):
        open_board(_config(), "/dev/does-not-exist")


def test_learning_cube_driver_resends_after_a_zero_and_reports_failed_configuration():
    """The cube driver re-sends a move the board could not parse, and turns sanity line 0 into an error."""
    with _board(protocol="learning-cube") as vb:
        board = open_board(_config(protocol="learning-cube"), vb.path)
        command, seen = vb.faults.command, []

        def damage_the_first(data: bytes) -> tuple[bytes, str]:
            seen.append(data)
            out, action = command(data)
            return (b"X" + out[1:] if len(seen) == 1 else out), action  # '{' lost

        vb.faults.command = damage_the_first
        board.move_to(np.array([10, 20]))  # 'X"position"...': five failed parses, five 0s
        # the 0s are awaited before the re-send (a stalled host may see a late one and re-send
        # again: the move is absolute, so that is harmless)
        assert board.retried >= 1 and vb.firmware.moves >= 1
        assert vb.physical_positions().tolist() == [10, 20]
        board.close()
    with _board(protocol="learning-cube", cube_firmware="3M") as vb:  # 3M with 2 drivers present
        with pytest.raises(SerialError, match="configuring 3 motor boards failed"):
            config = _config(
                protocol="learning-cube", cube_firmware="3M", min_steps=[0] * 3, max_steps=[9] * 3
            )
            open_board(config, vb.path)


def test_baud_follows_the_protocol_unless_given():
    """Without a baud the line speed is the protocol's firmware's: 115200 softik, 9600 cube."""
    assert _config().baud == 115200
    assert _config(protocol="learning-cube").baud == 9600
    assert _config(protocol="learning-cube", baud=57600).baud == 57600
    table = {"protocol": "learning-cube"}
    assert serial_config(table, *LIMITS).baud == 9600
