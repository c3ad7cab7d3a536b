"""The ``[rig.*]`` tables of params.toml, read with their keys checked (declared in :mod:`pipeline.config.keys`).

Every reader of a rig table gets it through :func:`rig_table`, which refuses an unknown table
under ``[rig]`` and an unknown key in any rig table (a misspelt ``youngs`` would otherwise leave
the default stiffness in place without a word). It checks the whole rig description, not only
the table asked for, because ``record`` stores that description for ``extract``: on a real rig
``record`` reads only ``[rig.motors]``, yet a misspelling anywhere must stop it before it
records, not ``extract`` after. What each key means is commented in
params.toml and documented by its reader: :func:`pipeline.rig.spec.spec_from_params` (cube,
finger, tendons, motors, markers), :func:`pipeline.rig.spec.solver_from_params` (solver) and
:func:`pipeline.rig.instance.gap_from_params` (instance).
"""

from __future__ import annotations

from typing import Any

from pipeline.config import check_keys, keys_of, section, tables_of

__all__ = ["RIG_TABLES", "rig_table"]

RIG_TABLES: dict[str, tuple[str, ...]] = {name: keys_of(f"rig.{name}") for name in tables_of("rig")}
"""The keys of each ``[rig.NAME]`` table, by NAME."""


def rig_table(params: dict[str, Any], name: str) -> dict[str, Any]:
    """The table ``[rig.NAME]`` of ``params``, once the whole ``[rig]`` description is checked.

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
