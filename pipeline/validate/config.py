"""The ``[validate]`` params table: what the study compares and how it picks the export.

Command-line options replace the table's values (None leaves them). Every key is checked, so
a misspelt one (``select_order``) is refused instead of leaving the default in place.
"""

from __future__ import annotations

from typing import Any

from pipeline.errors import ConfigError
from pipeline.models.fit import TARGETS, FitConfig
from pipeline.params import check_keys
from pipeline.validate.peers import PEERS
from pipeline.validate.study import DEFAULT_REGIONS, StudyConfig
from pipeline.validate.summary import Selection

__all__ = ["VALIDATE_KEYS", "validate_config"]

VALIDATE_KEYS = (
    "folds",
    "seed",
    "orders",
    "partitions",
    "regions",
    "ik_samples",
    "ik_samples_iterative",
    "select_by",
    "select_orders",
    "targets",
    "peers",
)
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
    study = StudyConfig(
        folds=folds if folds is not None else int(table.get("folds", 5)),
        seed=int(table.get("seed", 0)),
        orders=orders if orders is not None else tuple(table.get("orders", (1, 2, 3, 4, 5))),
        partitions=partitions
        if partitions is not None
        else tuple(table.get("partitions", ("grid", "kmeans", "tree"))),
        regions=regions if regions is not None else tuple(table.get("regions", DEFAULT_REGIONS)),
        fit=fit,
        ik_samples=int(table.get("ik_samples", 0)),
        ik_samples_iterative=int(table.get("ik_samples_iterative", 10)),
        targets=_names(table, "targets", TARGETS),
        peers=_names(table, "peers", PEERS),
    )
    allowed: Any = select_orders if select_orders is not None else table.get("select_orders", [1])
    return study, Selection(str(table.get("select_by", "forward_mean_mm")), allowed)


def _names(table: dict[str, Any], key: str, default: tuple[str, ...]) -> tuple[str, ...]:
    """A list-of-names key of ``[validate]`` (``targets``, ``peers``) as a tuple."""
    value = table.get(key, list(default))
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ConfigError(
            f"[validate] {key} must be a list of names from {list(default)}; got {value!r}"
        )
    return tuple(value)
