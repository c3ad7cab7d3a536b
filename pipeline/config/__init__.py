"""config: ``params.toml``, read once at the edge and checked against one declaration.

- :mod:`.keys`: every key's type, shape, range or choices, unit and default (the one place);
- :mod:`.check`: a loaded file checked against it, one line per bad value;
- :mod:`.tables`: finding and loading the file, reading raw tables, hashing parameters;
- :mod:`.params`: :class:`Params`, the parsed file the edge hands down, and :func:`load`;
- one module per stage (``rig``, ``rig_cameras``, ``board``, ``record``, ``extract``, ``fit``,
  ``validate``, ``export``, ``evaluate``, ``compute``, ``demo``) reading its tables into its
  typed config.

The CLI (or an API caller) calls :func:`load` once and hands the :class:`Params` (or a stage's
typed config from it) to the stage; docs/params.md describes the declaration, the layers and
how to add a key.
"""

from pipeline.config.check import check_values
from pipeline.config.keys import DECLARATION, REQUIRED, Key, default, keys_of, tables_of
from pipeline.config.params import Params, load
from pipeline.config.tables import (
    RIG_TABLES,
    TABLES,
    check_keys,
    find_params_file,
    from_table,
    load_params,
    params_hash,
    rig_table,
    section,
    shown_table,
)

__all__ = [
    "DECLARATION",
    "REQUIRED",
    "RIG_TABLES",
    "TABLES",
    "Key",
    "Params",
    "check_keys",
    "check_values",
    "default",
    "find_params_file",
    "from_table",
    "keys_of",
    "load",
    "load_params",
    "params_hash",
    "rig_table",
    "section",
    "shown_table",
    "tables_of",
]
