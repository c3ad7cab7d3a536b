"""Loading ``params.toml`` and reading its raw tables (inside :mod:`pipeline.config` only).

The file is found at the path given on the command line (``softik --params FILE``), else in
``$SOFTIK_PARAMS``, else as ``./params.toml``. Each stage reads its own table and records it,
with a hash, in the artifacts it writes, so a stage whose inputs and parameters did not change
can skip its work.

A misspelt name or a bad value must not fall back to a default silently: :func:`load_params`
checks the whole file against the declaration (:mod:`pipeline.config.keys`, checked by
:mod:`pipeline.config.check`), and the code that reads a table refuses its unknown keys and
sub-tables with :func:`check_keys` too (a table may come from elsewhere than the file).
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import tomllib
from collections.abc import Iterable
from pathlib import Path
from typing import Any, TypeVar

from pipeline._io import canonical_json
from pipeline.config.keys import MOVED, keys_of, tables_of
from pipeline.errors import ConfigError

T = TypeVar("T")

TABLES = tables_of("")
"""The top-level tables of ``params.toml``: the stages (and the rig) that read them."""
RIG_TABLES: dict[str, tuple[str, ...]] = {name: keys_of(f"rig.{name}") for name in tables_of("rig")}
"""The keys of each ``[rig.NAME]`` table, by NAME."""

__all__ = [
    "TABLES",
    "check_keys",
    "find_params_file",
    "from_table",
    "load_params",
    "section",
    "params_hash",
    "shown_table",
    "RIG_TABLES",
    "rig_table",
]


def find_params_file(path: str | os.PathLike[str] | None = None) -> Path:
    """Return the params file to use: ``path``, ``$SOFTIK_PARAMS`` or ``./params.toml``."""
    if path is not None:
        p = Path(path)
    elif os.environ.get("SOFTIK_PARAMS"):
        p = Path(os.environ["SOFTIK_PARAMS"])
    else:
        p = Path("params.toml")
    if not p.is_file():
        raise ConfigError(
            f"params file {str(p)!r} not found; run from the softik checkout or pass --params FILE"
        )
    return p


def load_params(path: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """Parse the params file into nested dicts.

    Raises:
        ConfigError: The file is missing, is not valid TOML (the message gives the line), has
            a table or key that is not declared, or a value of the wrong type, shape or range.
    """
    from pipeline.config.check import check_values

    p = find_params_file(path)
    try:
        with open(p, "rb") as fh:
            params = tomllib.load(fh)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{p}: invalid TOML: {e}; fix the file") from e
    check_values(params)
    return params


def section(params: dict[str, Any], dotted: str) -> dict[str, Any]:
    """Return the table ``dotted`` (for example ``"rig.finger"``) of ``params``.

    Raises:
        ConfigError: The table is missing.
    """
    node: Any = params
    for i, key in enumerate(dotted.split(".")):
        if not isinstance(node, dict) or key not in node:
            have = sorted(node) if isinstance(node, dict) else []
            where = ".".join(dotted.split(".")[:i]) or "top level"
            raise ConfigError(
                f"params.toml has no table [{dotted}] (missing {key!r} under {where}; present: {have})"
            )
        node = node[key]
    if not isinstance(node, dict):
        raise ConfigError(
            f"params.toml entry {dotted!r} must be a table, not {type(node).__name__}"
        )
    return node


def shown_table(params: dict[str, Any], dotted: str | None) -> dict[str, Any]:
    """The table ``dotted`` of ``params`` as a stage records it (all of them for None).

    Raises:
        ConfigError: The table is missing.
    """
    return section(params, dotted) if dotted else params


def params_hash(obj: Any) -> str:
    """sha256 of the canonical JSON of ``obj``: equal parameters give equal hashes."""
    return hashlib.sha256(canonical_json(obj).encode("utf-8")).hexdigest()


def _is_table(value: Any) -> bool:
    """A TOML table, or an array of tables (``[[cameras.poses]]``, ``markers = [{...}]``)."""
    if isinstance(value, list):
        return bool(value) and all(isinstance(v, dict) for v in value)
    return isinstance(value, dict)


def check_keys(
    table: dict[str, Any], known: Iterable[str], where: str, tables: Iterable[str] = ()
) -> None:
    """Refuse keys and sub-tables of the params table ``[where]`` that it does not have (a
    misspelling would otherwise fall back to the default silently).

    Args:
        table: The table's values.
        known: Its keys.
        where: Its name, e.g. ``"rig.finger"`` (shown as ``[rig.finger]``); a name already
            in brackets, like ``"[[cameras.poses]] #1"``, is shown as it is; ``""`` is the top
            level of the file.
        tables: Its sub-tables (and arrays of tables), e.g. ``("virtual",)`` for ``[serial]``.

    Raises:
        ConfigError: One line naming the unknown keys (or, when only tables are unknown, the
            unknown tables), the table, and the keys (tables) it knows.
    """
    keys, subs = set(known), set(tables)
    unknown = sorted(set(table) - keys - subs)
    if not unknown:
        return
    name = f"[{where}]" if where else "the top level of params.toml"
    if where.startswith("["):
        name = where
    moved = sorted(k for k in unknown if k in MOVED.get(where, {}))
    if moved:
        home = MOVED[where][moved[0]]
        raise ConfigError(
            f"{name} {moved[0]} moved to [{home}] {moved[0]}: delete it from {name} "
            f"and set it in [{home}] (one parameter for one fact)"
        )
    unknown_keys = [k for k in unknown if not _is_table(table[k])]
    if unknown_keys:
        raise ConfigError(f"{name} has unknown keys {unknown_keys}; known: {sorted(keys)}")
    raise ConfigError(f"{name} has unknown tables {unknown}; known: {sorted(subs)}")


def from_table(cls: type[T], table: dict[str, Any], where: str, **overrides: Any) -> T:
    """Build the config dataclass ``cls`` from the params table ``[where]``.

    Args:
        cls: A dataclass whose fields are the table's keys.
        table: The table's values.
        where: The table's name for messages, e.g. ``"evaluate"``.
        overrides: Values that replace the table's (command-line options); None is ignored.

    Raises:
        ConfigError: Unknown keys, or values the dataclass refuses.
    """
    check_keys(table, (f.name for f in dataclasses.fields(cls)), where)  # type: ignore[arg-type]
    values = {**table, **{k: v for k, v in overrides.items() if v is not None}}
    try:
        return cls(**values)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"[{where}]: {e}") from e


def rig_table(params: dict[str, Any], name: str) -> dict[str, Any]:
    """The table ``[rig.NAME]`` of ``params``, once the whole ``[rig]`` description is checked.

    It checks the whole rig description, not only the table asked for, because ``record``
    stores that description for ``extract``: on a real rig ``record`` reads only
    ``[rig.motors]``, yet a misspelling anywhere must stop it before it records, not
    ``extract`` after.

    Args:
        params: Parsed params.toml (or the parameters a recording stores).
        name: One of :data:`RIG_TABLES`, e.g. ``"finger"``.

    Raises:
        ConfigError: The table is missing, ``[rig]`` holds an unknown table or key, or a
            ``[rig.*]`` table an unknown key.
    """
    rig = section(params, "rig")
    check_keys(rig, (), "rig", tables=RIG_TABLES)
    for table, keys in RIG_TABLES.items():
        if table in rig:
            check_keys(section(params, f"rig.{table}"), keys, f"rig.{table}")
    return section(params, f"rig.{name}")
