"""Summaries of a study: per-configuration means over folds, the selection, the crossover.

A configuration is (partition, order, regions, target); its score is the mean over folds of a metric
(``forward_mean_mm`` by default, or ``ik_alpha_error``), and only configurations scored on
every fold compete. A :class:`Selection` says which metric picks the exported configuration
and which orders it may pick: first order by default, whose IK is an exact box-constrained QP
per region (microseconds a goal) where higher orders need iterative projected LM
(milliseconds); the best configuration over all orders is kept beside it, so the report can
show what the restriction costs in accuracy. The *best global model* is the best order with
one region. The *crossover* of a partition is the fewest regions at which first-order local
models reach the best global model's forward error. Both are about models fitted to the
samples (target ``samples``); the selection may pick either target. *Overtaking* answers, for
each global model (one region, one per order), the fewest first-order regions (any partition,
either target) whose IK control error is below that model's: where local linear models beat
one polynomial at inverse kinematics, and against which orders they never do. Peers are summarised the
same way (forward error and fit time) beside them and never selected.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.config.keys import choices
from pipeline.errors import ConfigError
from pipeline.models.fit import TARGETS
from pipeline.validate.study import CV_COLUMNS

__all__ = [
    "METRICS",
    "PEER_METRICS",
    "TIMING_METRICS",
    "SELECT_BY",
    "Selection",
    "Summary",
    "summarise",
]

METRICS = CV_COLUMNS[5:]  # every scored column of cv.csv
PEER_METRICS = ("forward_mean_mm", "forward_p95_mm", "fit_s")  # what a peer is scored on
# Wall-clock measurements: reported in cv.csv and report.md, never written into selected.json
# (and so into bundles), which must be byte-identical for the same inputs.
TIMING_METRICS = ("fit_s", "ik_query_s")
SELECT_BY = choices("validate", "select_by")


@dataclass(frozen=True)
class Selection:
    """How validate picks the configuration to export (``[validate] select_by``, ``select_orders``).

    Attributes:
        select_by: The metric whose mean over folds is lowest for the pick, one of
            :data:`SELECT_BY`.
        orders: Polynomial orders the pick may have; empty means any order of the study.
    """

    select_by: str = "forward_mean_mm"
    orders: tuple[int, ...] = (1,)

    def __post_init__(self) -> None:
        if self.select_by not in SELECT_BY:
            raise ConfigError(
                f"[validate] select_by must be one of {list(SELECT_BY)}; got {self.select_by!r}"
            )
        orders = self.orders
        if isinstance(orders, (str, bytes)) or not isinstance(orders, Sequence):
            raise ConfigError(
                f"[validate] select_orders must be a list of polynomial orders, like [1], or [] for any; got {orders!r}"
            )
        if any(isinstance(k, bool) or not isinstance(k, int) for k in orders) or len(
            set(orders)
        ) != len(orders):
            raise ConfigError(
                f"[validate] select_orders must list distinct integer orders, like [1] or [1, 2]; got {list(orders)!r}"
            )
        object.__setattr__(self, "orders", tuple(int(k) for k in orders))

    def allowed(self, study_orders: Sequence[int]) -> tuple[int, ...]:
        """The orders the pick may have among ``study_orders`` (sorted).

        Raises:
            ConfigError: An order of the selection is not one the study compares.
        """
        study = sorted(set(study_orders))
        missing = [k for k in self.orders if k not in study]
        if missing:
            raise ConfigError(
                f"[validate] select_orders {list(self.orders)} names order(s) {missing} the study "
                f"does not compare (orders {study}); set it (or --select-orders) to a subset of them, "
                "or [] (--select-orders any) for any order"
            )
        return tuple(sorted(self.orders)) if self.orders else tuple(study)


@dataclass(frozen=True)
class Summary:
    """Means and spreads per configuration, and what they say.

    Attributes:
        configs: One dict per (partition, order, regions, target): ``mean`` and ``std`` dicts
            per metric, ``folds`` scored, ``grid_shape``.
        best: The selected configuration (one of ``configs``), of an allowed order.
        best_any_order: The configuration ``select_by`` would pick over every order (``best``
            itself when that is of an allowed order).
        best_global: The best one-region configuration by forward error, or None.
        crossover: Per partition, the first-order configuration with the fewest regions that
            reaches the best global forward error, or None.
        best_first_order: Per partition, the best first-order configuration by ``select_by``.
        select_by: The selection metric.
        select_orders: The orders the selection was allowed to pick, sorted.
        peers: One dict per peer (``partition`` is its name): ``mean`` and ``std`` of
            :data:`PEER_METRICS`, ``folds``; in the study's order.
        best_peer: The peer of lowest mean forward error, or None without peers.
        overtaking: One dict per order with a global (one-region, samples) model scored on
            every fold, by order: ``global`` (that configuration) and ``local`` (the
            first-order configuration with the fewest regions, then the lowest IK control error,
            whose mean IK control error is below the global one's; None when none is).
    """

    configs: list[dict[str, Any]]
    best: dict[str, Any]
    best_any_order: dict[str, Any]
    best_global: dict[str, Any] | None
    crossover: dict[str, dict[str, Any] | None]
    best_first_order: dict[str, dict[str, Any] | None]
    select_by: str
    select_orders: tuple[int, ...]
    peers: list[dict[str, Any]]
    best_peer: dict[str, Any] | None
    overtaking: list[dict[str, Any]]


def _peer_summaries(peer_rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    groups: dict[str, list[dict[str, Any]]] = {}
    for row in peer_rows:
        groups.setdefault(row["partition"], []).append(row)
    out = []
    for name, members in groups.items():
        values = {m: np.array([r[m] for r in members], dtype=float) for m in PEER_METRICS}
        out.append(
            {
                "partition": name,
                "folds": len(members),
                "mean": {m: float(v.mean()) for m, v in values.items()},
                "std": {m: float(v.std()) for m, v in values.items()},
            }
        )
    return out


def summarise(
    rows: list[dict[str, Any]],
    folds: int,
    selection: Selection | None = None,
    peers: Sequence[dict[str, Any]] = (),
) -> Summary:
    """Group ``rows`` (see :class:`pipeline.validate.study.StudyResult`) and select.

    Args:
        rows: The study's scored (configuration, fold) rows.
        folds: Number of folds; only configurations scored on all of them compete.
        selection: Metric and allowed orders (default: forward error, first order only).
        peers: The peers' (peer, fold) rows.

    Raises:
        ConfigError: No configuration was scored on every fold, or none of an allowed order.
    """
    selection = selection if selection is not None else Selection()
    select_by = selection.select_by
    groups: dict[tuple[str, int, int, str], list[dict[str, Any]]] = {}
    for row in rows:
        key = (row["partition"], row["order"], row["regions"], row["target"])
        groups.setdefault(key, []).append(row)
    configs = []
    for (partition, order, regions, target), members in groups.items():
        values = {m: np.array([r[m] for r in members], dtype=float) for m in METRICS}
        configs.append(
            {
                "partition": partition,
                "order": order,
                "regions": regions,
                "target": target,
                "grid_shape": members[0].get("grid_shape", ""),
                "folds": len(members),
                "mean": {m: float(v.mean()) for m, v in values.items()},
                "std": {m: float(v.std()) for m, v in values.items()},
            }
        )
    complete = [c for c in configs if c["folds"] == folds]
    if not complete:
        raise ConfigError(
            "no configuration could be scored on every fold; use fewer regions or lower orders"
        )

    def score(c: dict[str, Any], metric: str = select_by) -> tuple[float, int, int, int]:
        return (c["mean"][metric], c["order"], c["regions"], TARGETS.index(c["target"]))

    allowed = tuple(sorted(selection.orders or {c["order"] for c in configs}))
    candidates = [c for c in complete if c["order"] in allowed]
    if not candidates:
        raise ConfigError(
            f"no configuration of order(s) {list(allowed)} ([validate] select_orders) was scored on "
            "every fold; use fewer regions, or allow more orders (select_orders = [] for any)"
        )
    best_any_order = min(complete, key=score)
    best = min(candidates, key=score)
    own = [c for c in complete if c["target"] == "samples"]
    singles = [c for c in own if c["regions"] == 1]
    best_global = min(singles, key=lambda c: score(c, "forward_mean_mm")) if singles else None
    crossover: dict[str, dict[str, Any] | None] = {}
    best_first: dict[str, dict[str, Any] | None] = {}
    for partition in dict.fromkeys(c["partition"] for c in configs):
        first = sorted(
            (c for c in own if c["partition"] == partition and c["order"] == 1),
            key=lambda c: c["regions"],
        )
        best_first[partition] = min(first, key=score) if first else None
        reach = [
            c
            for c in first
            if best_global is not None
            and c["mean"]["forward_mean_mm"] <= best_global["mean"]["forward_mean_mm"]
        ]
        crossover[partition] = reach[0] if reach else None
    peer_configs = _peer_summaries(peers)
    best_peer = min(peer_configs, key=lambda c: c["mean"]["forward_mean_mm"], default=None)
    local = [c for c in complete if c["order"] == 1 and c["regions"] > 1]
    whole = [c for c in singles if c["folds"] == folds]
    overtaking = []
    for order in sorted({c["order"] for c in whole}):
        glob = min(
            (c for c in whole if c["order"] == order), key=lambda c: score(c, "ik_alpha_error")
        )
        below = [c for c in local if c["mean"]["ik_alpha_error"] < glob["mean"]["ik_alpha_error"]]
        first = min(below, key=lambda c: (c["regions"], score(c, "ik_alpha_error")), default=None)
        overtaking.append({"order": order, "global": glob, "local": first})
    return Summary(
        configs,
        best,
        best_any_order,
        best_global,
        crossover,
        best_first,
        select_by,
        allowed,
        peer_configs,
        best_peer,
        overtaking,
    )
