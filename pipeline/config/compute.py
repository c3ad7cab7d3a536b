"""``[compute]``: where the parallel work of extract and validate runs, parsed once.

``workers`` sizes the local process pool (:mod:`pipeline.compute`, 0 = one per core); a
``scheduler`` (or ``--scheduler``) sends the tasks to a Dask cluster instead
(:mod:`pipeline.cluster`), with its ``retries`` and timeouts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from pipeline.cluster import ClusterConfig
from pipeline.config.keys import default, keys_of
from pipeline.config.tables import check_keys

__all__ = ["COMPUTE_KEYS", "ComputeConfig", "cluster_from_params", "compute_config"]

COMPUTE_KEYS = keys_of("compute")
"""The keys of ``[compute]``: the local pool's ``workers`` and the cluster's."""


@dataclass(frozen=True)
class ComputeConfig:
    """Where a stage's tasks run.

    Attributes:
        workers: Local worker processes, 0 = one per core.
        cluster: The Dask cluster to run on instead, or None (run locally).
    """

    workers: int = default("compute", "workers")
    cluster: ClusterConfig | None = None


def cluster_from_params(
    compute: dict[str, Any], scheduler: str | None = None
) -> ClusterConfig | None:
    """The cluster of ``[compute]`` (``scheduler``, ``retries``, ``connect_timeout``,
    ``worker_wait``), with ``scheduler`` (the ``--scheduler`` flag) taking precedence; None
    when neither names a scheduler, i.e. run locally.

    Every reader of ``[compute]`` calls this, so it checks the whole table, ``workers`` too.

    Raises:
        ConfigError: An unknown key in ``[compute]``, or a bad address or value.
    """
    check_keys(compute, COMPUTE_KEYS, "compute")
    address = (
        scheduler
        if scheduler is not None
        else str(compute.get("scheduler", default("compute", "scheduler")))
    )
    if not address.strip():
        return None
    return ClusterConfig(
        address=address.strip(),
        retries=int(compute.get("retries", default("compute", "retries"))),
        connect_timeout_s=float(
            compute.get("connect_timeout", default("compute", "connect_timeout"))
        ),
        worker_wait_s=float(compute.get("worker_wait", default("compute", "worker_wait"))),
    )


def compute_config(params: dict[str, Any], scheduler: str | None = None) -> ComputeConfig:
    """The ``[compute]`` table of ``params`` (defaults when absent), with ``--scheduler``.

    Raises:
        ConfigError: An unknown key, or a bad address or value.
    """
    table = params.get("compute", {})
    cluster = cluster_from_params(table, scheduler)
    return ComputeConfig(int(table.get("workers", default("compute", "workers"))), cluster)
