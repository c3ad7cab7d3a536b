"""The motor board: serial protocols, host drivers, and the virtual board on a pseudo-terminal.

:func:`open_board` returns a connected driver for the configured protocol; both drivers have
``connect``, ``move_to``, ``wait_settled``, ``stop`` and ``close``.
"""

from pipeline.rig.board._link import Link
from pipeline.rig.board.config import BACKENDS, PROTOCOLS, BoardConfig
from pipeline.rig.board.cube_driver import CubeBoard
from pipeline.rig.board.driver import SoftikBoard
from pipeline.rig.board.faults import Faults
from pipeline.rig.board.motion import move_duration, positions_at
from pipeline.rig.board.virtual import VirtualBoard

__all__ = [
    "BACKENDS",
    "PROTOCOLS",
    "BoardConfig",
    "CubeBoard",
    "Faults",
    "SoftikBoard",
    "VirtualBoard",
    "move_duration",
    "open_board",
    "positions_at",
]


def open_board(config: BoardConfig, path: str | None = None) -> SoftikBoard | CubeBoard:
    """Open the port (``path``, else ``config.port``) and connect with the configured protocol.

    Raises:
        SerialError: The port cannot be opened or the board does not answer.
    """
    link = Link(path or config.port, config.baud)
    board: SoftikBoard | CubeBoard = (SoftikBoard if config.protocol == "softik" else CubeBoard)(
        config, link
    )
    try:
        board.connect()
    except BaseException:
        link.close()
        raise
    return board
