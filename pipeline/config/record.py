"""``[record]`` and the tables a recording depends on, parsed once.

A recording stores the tables it depends on (:data:`PARAM_TABLES`, with ``--cameras``
applied), and its spec hash is theirs: a recording of other parameters is never overwritten.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.config.keys import default
from pipeline.config.tables import from_table, section

if TYPE_CHECKING:
    from pipeline.record.config import RecordConfig

__all__ = [
    "PARAM_TABLES",
    "camera_fps",
    "effective_params",
    "record_config",
    "record_from_table",
    "sweep_box",
]

PARAM_TABLES = ("rig", "cameras", "serial", "record")  # what a recording depends on, and records


def effective_params(params: dict[str, Any], cameras: int | None) -> dict[str, Any]:
    """The tables a recording depends on, with ``--cameras`` applied to ``[cameras] count``.

    Raises:
        ConfigError: ``--cameras`` is given and ``[cameras]`` is missing.
    """
    eff = {k: copy.deepcopy(params[k]) for k in PARAM_TABLES if k in params}
    if cameras is not None:
        section(eff, "cameras")["count"] = int(cameras)
    return eff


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


def camera_fps(params: dict[str, Any]) -> float:
    """The cameras' frame rate ``[cameras] fps`` [Hz] (the record schedule's frame clock).

    Raises:
        ConfigError: ``[cameras]`` is missing.
    """
    return float(section(params, "cameras").get("fps", default("cameras", "fps")))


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
