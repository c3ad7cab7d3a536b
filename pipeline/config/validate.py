"""``[validate]``: what the study compares and how it picks the export, parsed once.

Command-line options replace the table's values (None leaves them). Every key is checked, so
a misspelt one (``select_order``) is refused instead of leaving the default in place.
"""

from __future__ import annotations

from typing import Any

from pipeline.config.keys import default, keys_of
from pipeline.config.tables import check_keys
from pipeline.errors import ConfigError
from pipeline.models.fit import FitConfig
from pipeline.validate.study import StudyConfig
from pipeline.validate.summary import Selection

__all__ = ["VALIDATE_KEYS", "validate_config"]

VALIDATE_KEYS = keys_of("validate")
"""The keys of ``[validate]``."""


def validate_config(
    table: dict[str, Any],
    fit: FitConfig,
    *,
    folds: int | None = None,
    orders: tuple[int, ...] | None = None,
    partitions: tuple[str, ...] | None = None,
    regions: tuple[int, ...] | None = None,
    select_orders: tuple[int, ...] | None = None,
) -> tuple[StudyConfig, Selection]:
    """The study and the selection rule from ``[validate]`` and the command-line overrides.

    Args:
        table: The ``[validate]`` table.
        fit: The base fit configuration (from ``[fit]``).
        folds: Number of folds (``--folds``).
        orders: Polynomial orders (``--orders``).
        partitions: Partition kinds (``--partition``).
        regions: Numbers of regions (``--regions``).
        select_orders: Orders the pick may have, () for any (``--select-orders``).

    Raises:
        ConfigError: An unknown key or a bad value.
    """
    check_keys(table, VALIDATE_KEYS, "validate")
    v = {key: table.get(key, default("validate", key)) for key in VALIDATE_KEYS}
    study = StudyConfig(
        folds=folds if folds is not None else int(v["folds"]),
        seed=int(v["seed"]),
        orders=orders if orders is not None else tuple(v["orders"]),
        partitions=partitions if partitions is not None else tuple(v["partitions"]),
        regions=regions if regions is not None else tuple(v["regions"]),
        fit=fit,
        ik_samples=int(v["ik_samples"]),
        ik_samples_iterative=int(v["ik_samples_iterative"]),
        targets=_names(v, "targets"),
        peers=_names(v, "peers"),
    )
    allowed: Any = select_orders if select_orders is not None else v["select_orders"]
    return study, Selection(str(v["select_by"]), allowed)


def _names(values: dict[str, Any], key: str) -> tuple[str, ...]:
    """A list-of-names key of ``[validate]`` (``targets``, ``peers``) as a tuple."""
    value = values[key]
    if isinstance(value, tuple):
        return value
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        known = list(default("validate", key))
        raise ConfigError(f"[validate] {key} must be a list of names from {known}; got {value!r}")
    return tuple(value)
