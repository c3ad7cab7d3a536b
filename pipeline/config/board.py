"""``[serial]`` and the robot's motor limits: the motor board's configuration, parsed once.

The limits come from one place, ``[rig.motors] min_steps`` and ``max_steps`` (a fact of the
robot, which the simulator's :class:`~pipeline.rig.motors.MotorSpec` reads from the same
table); ``[serial]`` says how the board is reached and driven. Sub-tables such as
``[serial.virtual]`` belong to a backend, not to the board, and are handed on as they are.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline._io import canonical_json
from pipeline.config.keys import default
from pipeline.config.tables import check_keys, rig_table, section
from pipeline.errors import ConfigError
from pipeline.rig.board.config import SERIAL_KEYS, SERIAL_TABLES, BoardConfig

__all__ = ["VirtualLine", "board_config", "motor_limits", "serial_config", "virtual_line"]


@dataclass(frozen=True)
class VirtualLine:
    """How the emulated board of the virtual rig runs (``[serial.virtual]``).

    Attributes:
        time_scale: Simulated seconds per real second (> 0).
        boot_delay: Simulated time from reset to ready [s].
    """

    time_scale: float = default("serial.virtual", "time_scale")
    boot_delay: float = default("serial.virtual", "boot_delay")


def motor_limits(params: dict[str, Any]) -> tuple[list[int], list[int]]:
    """The robot's motor limits [steps], ``([rig.motors] min_steps, max_steps)``, each (P,).

    Raises:
        ConfigError: ``[rig]`` or ``[rig.motors]`` is missing, lacks a limit, or has an
            unknown key or table.
    """
    motors = rig_table(params, "motors")
    for key in ("min_steps", "max_steps"):
        if key not in motors:
            raise ConfigError(f"[rig.motors] is missing {key!r}; present: {sorted(motors)}")
    return motors["min_steps"], motors["max_steps"]


def serial_config(table: dict[str, Any], min_steps: Any, max_steps: Any) -> BoardConfig:
    """The :class:`BoardConfig` of the ``[serial]`` table and the robot's limits [steps].

    Raises:
        ConfigError: An unknown key or sub-table, or a bad value (the message names it).
    """
    check_keys(table, SERIAL_KEYS, "serial", tables=SERIAL_TABLES)
    extra = {k: v for k, v in table.items() if k in SERIAL_TABLES}
    for name, sub in extra.items():
        if not isinstance(sub, dict):
            raise ConfigError(f"[serial] {name} must be a table, got {sub!r}")
        check_keys(sub, SERIAL_TABLES[name], f"serial.{name}")
    kwargs = {k: v for k, v in table.items() if k in SERIAL_KEYS}
    return BoardConfig(
        min_steps=np.asarray(min_steps),
        max_steps=np.asarray(max_steps),
        extra_text=canonical_json(extra),
        **kwargs,
    )


def board_config(params: dict[str, Any]) -> BoardConfig:
    """The board configuration: ``[serial]`` with the robot's limits from ``[rig.motors]``.

    Raises:
        ConfigError: A missing table, an unknown key or a bad value.
    """
    low, high = motor_limits(params)
    return serial_config(section(params, "serial"), low, high)


def virtual_line(params: dict[str, Any]) -> VirtualLine:
    """The :class:`VirtualLine` of ``[serial.virtual]`` (declared defaults for absent keys).

    Raises:
        ConfigError: ``[serial]`` is missing, or a bad ``[serial]`` table.
    """
    table = board_config(params).extra.get("virtual", {})
    return VirtualLine(
        float(table.get("time_scale", default("serial.virtual", "time_scale"))),
        float(table.get("boot_delay", default("serial.virtual", "boot_delay"))),
    )
