"""``[record]`` and the tables a recording depends on, parsed once.

A recording stores the tables it depends on (:data:`PARAM_TABLES`, with ``--cameras``
applied), and its spec hash is theirs: a recording of other parameters is never overwritten.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.config.tables import from_table, section

if TYPE_CHECKING:
    from pipeline.config.params import Params
    from pipeline.record.config import RecordConfig

__all__ = [
    "PARAM_TABLES",
    "VOLATILE_SERIAL",
    "record_config",
    "record_from_table",
    "spec_params",
    "sweep_box",
]

PARAM_TABLES = ("rig", "cameras", "serial", "record")  # what a recording depends on, and records


VOLATILE_SERIAL = (
    "port",
    "timeout",
    "retries",
    "ready_timeout",
    "move_timeout",
    "poll_interval",
    "boot_wait",
    "virtual",
)
"""Keys (and the sub-table) of ``[serial]`` that say how the line is driven, not what is
recorded: a recording's spec hash leaves them out, so another port or timeout resumes it."""


def spec_params(tables: Params, baud: int, extract: dict[str, Any] | None = None) -> dict[str, Any]:
    """The parameters a recording's spec hash covers (and its manifest holds).

    Args:
        tables: The tables the recording stores (:data:`PARAM_TABLES`, ``--cameras`` applied).
        baud: The line speed the board runs at [bit/s] (``[serial] baud``, or the protocol's
            when not given), recorded in ``[serial]``.
        extract: ``[extract]`` as given, when it decides where samples go (an adaptive plan).

    Returns:
        A fresh copy of ``tables`` with ``extract``, ``[serial] baud`` set and the
        :data:`VOLATILE_SERIAL` keys left out.
    """
    content = tables.tables()
    if extract is not None:
        content["extract"] = extract
    content.setdefault("serial", {})["baud"] = baud
    for volatile in VOLATILE_SERIAL:
        content.get("serial", {}).pop(volatile, None)
    return content


def record_config(params: dict[str, Any], **overrides: Any) -> RecordConfig:
    """The :class:`RecordConfig` of ``[record]``, with non-None ``overrides`` (CLI flags).

    Raises:
        ConfigError: ``[record]`` is missing, or has an unknown key or a bad value.
    """
    return record_from_table(section(params, "record"), **overrides)


def record_from_table(table: dict[str, Any], **overrides: Any) -> RecordConfig:
    """The :class:`RecordConfig` of the ``[record]`` table, with non-None ``overrides`` (CLI
    flags) taking precedence.

    Raises:
        ConfigError: An unknown key or a bad value.
    """
    from pipeline.record.config import RecordConfig  # the stage's package imports this one

    return from_table(RecordConfig, table, "record", **overrides)


def sweep_box(
    min_steps: Sequence[int],
    max_steps: Sequence[int],
    sweep_min: Sequence[int] = (),
    sweep_max: Sequence[int] = (),
    home: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """The box a plan sweeps [steps], each shape (P,): ``[record] sweep_min`` .. ``sweep_max``.

    An empty ``sweep_max`` is the motors' upper limits. An empty ``sweep_min`` is home (0, each
    tendon just taut) when the motors are homed, since below home a tendon is slack and the
    shape says nothing about its motor, and the motors' lower limits otherwise.
    """
    lo = np.asarray(min_steps, dtype=np.int64)
    if sweep_min:
        lo = np.asarray(sweep_min, dtype=np.int64)
    elif home:
        lo = np.maximum(lo, 0)
    hi = np.asarray(sweep_max if sweep_max else max_steps, dtype=np.int64)
    return lo, hi
