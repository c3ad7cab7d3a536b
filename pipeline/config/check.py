"""Checking a loaded ``params.toml`` against the declaration (:mod:`pipeline.config.keys`).

Every table in the file must be declared, every key in it must be one of its keys, and every
value must have the declared type, shape and range: the first that is not is one
:class:`~pipeline.errors.ConfigError` line naming the table, the key, the value given (as TOML
writes it) and what is allowed. A bool is not a number here, although Python's ``True`` is an
``int``: ``grid = true`` is refused. Whether values agree with each other (min below max, a
camera inside the cube, a RealSense stream size) is each reader's to check.
"""

from __future__ import annotations

import json
import math
from typing import Any

from pipeline.config.keys import ARRAYS, DECLARATION, MOTORS, Key, keys_of, tables_of
from pipeline.errors import ConfigError

__all__ = ["check_values", "check_value", "motor_count"]


def _toml(value: Any) -> str:
    """A value as TOML writes it: ``true``, ``"none"``, ``[1, 2]``."""
    return json.dumps(value, ensure_ascii=False, separators=(", ", " = "), default=str)


def _scalar_ok(key: Key, v: Any) -> bool:
    if key.kind is bool:
        return isinstance(v, bool)
    if isinstance(v, bool):
        return False
    if key.kind is int:
        ok = isinstance(v, int)
    elif key.kind is float:
        ok = isinstance(v, (int, float)) and math.isfinite(v)
    else:
        ok = isinstance(v, str)
    if not ok:
        return False
    if key.choices and v not in key.choices:
        return False
    if key.low is not None and (v <= key.low if key.open_low else v < key.low):
        return False
    return key.high is None or v <= key.high


def motor_count(params: dict[str, Any]) -> int | None:
    """The number of tendons (motors) P: the length of ``[rig.tendons] offsets``, if given."""
    rig = params.get("rig")
    tendons = rig.get("tendons") if isinstance(rig, dict) else None
    offsets = tendons.get("offsets") if isinstance(tendons, dict) else None
    return len(offsets) if isinstance(offsets, list) and offsets else None


def check_value(where: str, name: str, key: Key, value: Any, motors: int | None) -> None:
    """Refuse one value that does not fit its declaration.

    Args:
        where: The table, as shown: ``[record]``, ``[[cameras.poses]] #1``.
        name: The key.
        key: Its declaration.
        value: The value given.
        motors: P, for per-motor lists (None: not known, lengths are not checked).

    Raises:
        ConfigError: ``[record] grid = 5.5: expected an integer >= 1 [levels per motor]``.
    """

    def refuse(why: str = "") -> None:
        raise ConfigError(f"{where} {name} = {_toml(value)}: {why or 'expected'} {key.allowed()}")

    if key.per_motor_or_one:
        items = value if isinstance(value, list) else [value]
        if isinstance(value, list) and motors is not None and len(value) not in (1, motors):
            refuse(f"{len(value)} values for {motors} motors; expected")
        if not items or not all(_scalar_ok(key, v) for v in items):
            refuse()
        return
    if not key.shape:
        if not _scalar_ok(key, value):
            refuse()
        return
    if not isinstance(value, list):
        refuse()
    want = key.shape[0]
    if want == MOTORS:
        want = motors
    if want is not None and len(value) != want:
        if key.shape[0] == MOTORS:
            refuse(
                f"{len(value)} values for {want} motors (the tendons of [rig.tendons] offsets); expected"
            )
        refuse(f"{len(value)} values; expected")
    for v in value:
        if len(key.shape) == 2:
            if not isinstance(v, list) or len(v) != key.shape[1]:
                refuse()
            if not all(_scalar_ok(key, x) for x in v):
                refuse()
        elif not _scalar_ok(key, v):
            refuse()


def _check_table(path: str, table: dict[str, Any], where: str, motors: int | None) -> None:
    """Check ``[path]``, shown as ``where`` (``rig.finger``, or ``[[cameras.poses]] #1`` as is)."""
    from pipeline.config.tables import check_keys

    subs = tables_of(path)
    check_keys(table, keys_of(path), where, tables=subs)
    shown = where if where.startswith("[") else f"[{where}]"
    declared = DECLARATION[path]
    for name, value in table.items():
        if name in declared:
            check_value(shown, name, declared[name], value, motors)
    for sub in subs:
        if sub not in table:
            continue
        child, value = f"{path}.{sub}", table[sub]
        if child in ARRAYS:
            if not isinstance(value, list) or not all(isinstance(e, dict) for e in value):
                raise ConfigError(f"{shown} {sub} must be an array of tables, got {_toml(value)}")
            for i, entry in enumerate(value):
                entry_where = (
                    f"[[{child}]] #{i}" if child == "cameras.poses" else f"{shown} {sub}[{i}]"
                )
                _check_table(child, entry, entry_where, motors)
        elif not isinstance(value, dict):
            raise ConfigError(
                f"params.toml entry {child!r} must be a table, not {type(value).__name__}"
            )
        else:
            _check_table(child, value, child, motors)


def check_values(params: dict[str, Any]) -> None:
    """Check every table, key and value of a parsed params file against the declaration.

    Raises:
        ConfigError: The first unknown table or key, or bad value, in one line.
    """
    from pipeline.config.tables import check_keys

    check_keys(params, (), "", tables=tables_of(""))
    motors = motor_count(params)
    for top in tables_of(""):
        if top in params:
            value = params[top]
            if not isinstance(value, dict):
                raise ConfigError(
                    f"params.toml entry {top!r} must be a table, not {type(value).__name__}"
                )
            _check_table(top, value, top, motors)
