"""Summaries of a study: per-configuration means over folds, the selection, the crossover.

A configuration is (partition, order, regions); its score is the mean over folds of a metric
(``forward_mean_mm`` by default, or ``ik_alpha_error``), and only configurations scored on
every fold compete. The *best global model* is the best order with one region. The
*crossover* of a partition is the fewest regions at which first-order local models reach
the best global model's forward error.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.errors import ConfigError
from pipeline.validate.study import CV_COLUMNS

__all__ = ["METRICS", "TIMING_METRICS", "SELECT_BY", "Summary", "summarise"]

METRICS = CV_COLUMNS[4:]  # every scored column of cv.csv
# Wall-clock measurements: reported in cv.csv and report.md, never written into selected.json
# (and so into bundles), which must be byte-identical for the same inputs.
TIMING_METRICS = ("fit_s", "ik_query_s")
SELECT_BY = ("forward_mean_mm", "ik_alpha_error")


@dataclass(frozen=True)
class Summary:
    """Means and spreads per configuration, and what they say.

    Attributes:
        configs: One dict per (partition, order, regions): ``mean`` and ``std`` dicts per
            metric, ``folds`` scored, ``grid_shape``.
        best: The selected configuration (one of ``configs``).
        best_global: The best one-region configuration by forward error, or None.
        crossover: Per partition, the first-order configuration with the fewest regions that
            reaches the best global forward error, or None.
        best_first_order: Per partition, the best first-order configuration by ``select_by``.
        select_by: The selection metric.
    """

    configs: list[dict[str, Any]]
    best: dict[str, Any]
    best_global: dict[str, Any] | None
    crossover: dict[str, dict[str, Any] | None]
    best_first_order: dict[str, dict[str, Any] | None]
    select_by: str


def summarise(
    rows: list[dict[str, Any]], folds: int, select_by: str = "forward_mean_mm"
) -> Summary:
    """Group ``rows`` (see :class:`pipeline.validate.study.StudyResult`) and select.

    Raises:
        ConfigError: Unknown metric, or no configuration was scored on every fold.
    """
    if select_by not in SELECT_BY:
        raise ConfigError(f"select_by must be one of {list(SELECT_BY)}; got {select_by!r}")
    groups: dict[tuple[str, int, int], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["partition"], row["order"], row["regions"]), []).append(row)
    configs = []
    for (partition, order, regions), members in groups.items():
        values = {m: np.array([r[m] for r in members], dtype=float) for m in METRICS}
        configs.append(
            {
                "partition": partition,
                "order": order,
                "regions": regions,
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

    def score(c: dict[str, Any], metric: str = select_by) -> tuple[float, int, int]:
        return (c["mean"][metric], c["order"], c["regions"])

    best = min(complete, key=score)
    singles = [c for c in complete if c["regions"] == 1]
    best_global = min(singles, key=lambda c: score(c, "forward_mean_mm")) if singles else None
    crossover: dict[str, dict[str, Any] | None] = {}
    best_first: dict[str, dict[str, Any] | None] = {}
    for partition in dict.fromkeys(c["partition"] for c in configs):
        first = sorted(
            (c for c in complete if c["partition"] == partition and c["order"] == 1),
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
    return Summary(configs, best, best_global, crossover, best_first, select_by)
