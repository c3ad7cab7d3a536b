"""The cross-validation study: order × number of regions × partition, k folds, in parallel.

The samples are split into ``folds`` folds by a seeded permutation. One task is one (fold,
partition): it fits every order and number of regions R of the sweep on the other folds and
scores the held-out fold (forward error, IK control error and residual, fit and query time;
:mod:`pipeline.validate.metrics`). The exact first-order box solver answers every held-out
goal; the iterative solvers (higher orders, k-means cells) take milliseconds per goal, so
they answer the first ``ik_samples_iterative`` held-out goals of each fold (held-out goals
come in a seeded random order, so this is a random subset). The ``tree`` partition is grown once per
(task, order) to the largest R and cut at each R (:class:`pipeline.models.tree.TreeGrowth`), so its ``fit_s``
includes that growth; a ``grid`` R is realised as the nearest grid shape
(:func:`pipeline.models.grid_shape_for`) and reported with its real cell count. An R the
data cannot support (fewer training samples per region than the order has coefficients) is
dropped from the sweep; a configuration whose fit still fails (a starved region) is recorded
as skipped, with the reason. Tasks run through :func:`pipeline.compute.map_tasks`, on local
processes or on a Dask cluster; the rows are sorted afterwards, so the result is the same.

Two more families share the folds. With ``spline`` among ``targets``, each first-order grid
and tree task also fits the regions to a thin-plate spline of its training fold
(:mod:`pipeline.models.distil`; the spline's smoothing is chosen by inner cross-validation on
that training fold alone), swept over every R (the dense grid supports any). And each peer
(:mod:`pipeline.validate.peers`) is one task per fold, scored for forward error only; its rows
are kept apart (``StudyResult.peers``) and never compete in the selection.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from pipeline.compute import map_tasks
from pipeline.config.keys import default
from pipeline.errors import ConfigError, FitError
from pipeline.models import (
    FitConfig,
    FitData,
    build_partition,
    fit_on_partition,
    grow_tree_for,
    n_terms,
)
from pipeline.models.distil import distil_data
from pipeline.models.fit import TARGETS
from pipeline.models.partitions import grid_shape_for
from pipeline.runtime.partition import BOX_PARTITIONS, Partition
from pipeline.validate.ik import solve_goals
from pipeline.validate.metrics import forward_errors, ik_errors
from pipeline.validate.peers import PEERS, check_peer_sizes, score_peer

if TYPE_CHECKING:
    from pipeline.cluster import ClusterConfig

__all__ = ["DEFAULT_REGIONS", "CV_COLUMNS", "StudyConfig", "StudyResult", "fold_of", "run_study"]

DEFAULT_REGIONS = default("validate", "regions")
CV_COLUMNS = (
    "partition",
    "order",
    "regions",
    "target",
    "fold",
    "forward_mean_mm",
    "forward_p95_mm",
    "ik_alpha_error",
    "ik_residual_mm",
    "fit_s",
    "ik_query_s",
)


@dataclass(frozen=True)
class StudyConfig:
    """What to cross-validate.

    Attributes:
        folds: Number of folds k >= 2.
        seed: Seed of the fold split.
        orders: Polynomial orders to compare.
        partitions: Partition kinds to compare.
        regions: Numbers of regions to sweep (capped by what the data supports).
        fit: The base fit configuration (ridge, borrowing, seeds); order, partition and
            regions are set per configuration.
        ik_samples: Held-out samples per fold solved by the exact first-order box solver
            (0: all).
        ik_samples_iterative: Held-out samples per fold solved by the slower solvers
            (higher orders: projected LM; k-means cells: polytope branch and bound) (0: all).
        targets: What the local models are fitted to: ``samples`` (every order and
            partition), ``spline`` (first order, grid and tree partitions).
        peers: Generic regressors scored beside them (:data:`pipeline.validate.peers.PEERS`).
    """

    folds: int = default("validate", "folds")
    seed: int = default("validate", "seed")
    orders: tuple[int, ...] = default("validate", "orders")
    partitions: tuple[str, ...] = default("validate", "partitions")
    regions: tuple[int, ...] = default("validate", "regions")
    fit: FitConfig = field(default_factory=FitConfig)
    ik_samples: int = default("validate", "ik_samples")
    ik_samples_iterative: int = default("validate", "ik_samples_iterative")
    targets: tuple[str, ...] = default("validate", "targets")
    peers: tuple[str, ...] = default("validate", "peers")

    def __post_init__(self) -> None:
        if self.folds < 2:
            raise ConfigError(f"--folds must be >= 2; got {self.folds}")
        if not self.orders or not self.partitions or not self.regions:
            raise ConfigError("orders, partitions and regions must each list at least one value")
        for p in self.partitions:
            FitConfig(partition=p)  # raises FitError naming the valid ones
        for k in self.orders:
            FitConfig(order=k)
        if min(self.regions) < 1 or self.ik_samples < 0 or self.ik_samples_iterative < 0:
            raise ConfigError("regions must be >= 1 and ik_samples, ik_samples_iterative >= 0")
        if not self.targets or not set(self.targets) <= set(TARGETS):
            raise ConfigError(
                f"[validate] targets must list some of {list(TARGETS)}; got {list(self.targets)}"
            )
        if not set(self.peers) <= set(PEERS) or len(set(self.peers)) != len(self.peers):
            raise ConfigError(
                f"[validate] peers must list distinct peers of {list(PEERS)}, or [] for none; "
                f"got {list(self.peers)}"
            )

    @property
    def spline_target(self) -> bool:
        """Whether the study fits first-order grid/tree regions to the spline."""
        return (
            "spline" in self.targets
            and 1 in self.orders
            and any(p in BOX_PARTITIONS for p in self.partitions)
        )


@dataclass(frozen=True)
class StudyResult:
    """Everything the study measured.

    Attributes:
        rows: One dict per (partition, order, regions, target, fold) with :data:`CV_COLUMNS` keys
            plus ``requested`` (the R asked for), ``grid_shape`` (grid only) and
            ``selector_hit`` (share of held-out shapes the selector tree sends to the region
            holding their own α; None without a selector).
        skipped: One dict per configuration that could not be fitted, with ``reason``.
        seconds: Wall time of the whole study [s].
        workers: Local worker processes used; 0 when the study ran on a Dask cluster.
        peers: One dict per (peer, fold) with :data:`CV_COLUMNS` keys (``order`` and the IK
            columns None), in the order of ``StudyConfig.peers``.
    """

    rows: list[dict[str, Any]]
    skipped: list[dict[str, Any]]
    seconds: float
    workers: int
    peers: list[dict[str, Any]] = field(default_factory=list)


def fold_of(n_samples: int, folds: int, seed: int) -> np.ndarray:
    """Fold index of every sample, shape (S,): a seeded permutation dealt round-robin."""
    if n_samples < folds:
        raise ConfigError(f"{folds} folds need at least {folds} samples; the table has {n_samples}")
    perm = np.random.default_rng(seed).permutation(n_samples)
    out = np.empty(n_samples, dtype=np.int64)
    out[perm] = np.arange(n_samples) % folds
    return out


@dataclass(frozen=True)
class _Task:
    fold: int
    partition: str
    orders: tuple[int, ...]
    regions: tuple[tuple[int, ...], ...]  # the sweep of each order
    train: FitData
    test_alpha: np.ndarray
    test_shapes: np.ndarray
    fit: FitConfig
    ik_samples: int
    ik_samples_iterative: int
    spline_regions: tuple[int, ...] = ()  # first-order sweep fitted to the spline; () for none


@dataclass(frozen=True)
class _PeerTask:
    fold: int
    peer: str
    train: FitData
    test_alpha: np.ndarray
    test_shapes: np.ndarray
    seed: int


def supported_regions(
    regions: tuple[int, ...], n_train: int, order: int, n_motors: int
) -> tuple[int, ...]:
    """The R values with at least as many training samples per region as coefficients."""
    t = n_terms(n_motors, order)
    return tuple(r for r in regions if r * t <= n_train)


def _score(
    task: _Task,
    train: FitData,
    order: int,
    partition: Partition,
    config: FitConfig,
    build_s: float,
) -> dict[str, Any]:
    t0 = time.perf_counter()
    model = fit_on_partition(train, config, partition)
    fit_s = build_s + time.perf_counter() - t0
    fwd_mean, fwd_p95 = forward_errors(model, task.test_alpha, task.test_shapes)
    exact = model.order == 1 and partition.kind != "kmeans"
    limit = task.ik_samples if exact else task.ik_samples_iterative
    take = task.test_alpha.shape[0] if limit == 0 else min(limit, task.test_alpha.shape[0])
    alpha_hat, residual_mm, query_s = solve_goals(model, task.test_shapes[:take])
    alpha_err, resid = ik_errors(task.test_alpha[:take], alpha_hat, residual_mm)
    return {
        "partition": task.partition,
        "order": order,
        "regions": model.n_regions,
        "target": config.target,
        "fold": task.fold,
        "forward_mean_mm": fwd_mean,
        "forward_p95_mm": fwd_p95,
        "ik_alpha_error": alpha_err,
        "ik_residual_mm": resid,
        "fit_s": fit_s,
        "ik_query_s": query_s,
        "selector_hit": _selector_hit(model, task.test_alpha, task.test_shapes),
    }


def _selector_hit(model: Any, alpha: np.ndarray, shapes: np.ndarray) -> float | None:
    """Share of held-out shapes the selector tree sends to the region of their own α (None if no tree)."""
    if model.selector is None:
        return None
    return float(np.mean(model.select_region(shapes) == model.region_of(alpha)))


def _sweep(
    task: _Task,
    train: FitData,
    target: str,
    sweeps: tuple[tuple[int, tuple[int, ...]], ...],
    setup_s: float = 0.0,
) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Fit and score every (order, R) of ``sweeps`` on ``train`` (``setup_s``: its cost [s])."""
    rows: list[dict[str, Any]] = []
    skipped: list[dict[str, Any]] = []
    partitions: dict[int, tuple[Partition, float]] = {}
    for order, sweep in sweeps:
        base = replace(task.fit, order=order, partition=task.partition, target=target)
        growth, growth_s = None, setup_s
        if task.partition == "tree":
            t0 = time.perf_counter()
            growth = grow_tree_for(train, base, max(sweep))
            growth_s += time.perf_counter() - t0
        done: set[Any] = set()
        for requested in sweep:
            config = replace(base, regions=requested)
            key: Any = requested
            if task.partition == "grid":
                key = grid_shape_for(requested, train.alpha)
                config = replace(config, grid_shape=key)
            elif growth is not None:
                key = min(requested, growth.max_leaves)
            if key in done:
                continue
            done.add(key)
            try:
                if task.partition == "kmeans" and requested in partitions:
                    partition, build_s = partitions[requested]
                else:
                    t0 = time.perf_counter()
                    partition = build_partition(train, config, growth)
                    build_s = growth_s + time.perf_counter() - t0
                    if task.partition == "kmeans":
                        partitions[requested] = (partition, build_s)
                row = _score(task, train, order, partition, config, build_s)
            except FitError as e:
                skipped.append(_skip(task, order, requested, target, e))
                continue
            row["requested"] = requested
            row["grid_shape"] = "x".join(map(str, key)) if task.partition == "grid" else ""
            rows.append(row)
    return rows, skipped


def _skip(task: _Task, order: int, regions: int, target: str, e: FitError) -> dict[str, Any]:
    return {
        "partition": task.partition,
        "order": order,
        "regions": regions,
        "target": target,
        "fold": task.fold,
        "reason": str(e),
    }


def run_task(task: _Task | _PeerTask) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Score one (fold, partition) or one (fold, peer); pure, so it runs in any process.

    A (fold, partition) task fits every (order, R) of its sweep to the samples, then (with
    ``spline_regions``) fits one spline to the training fold and every first-order R to it;
    the spline's fit is counted in those rows' ``fit_s``. k-means partitions do not depend on
    the order, so each R is clustered once per task.
    """
    import sklearn.tree  # noqa: F401  (imported before timing, so no fit_s pays for it)

    if isinstance(task, _PeerTask):
        row = score_peer(
            task.peer, task.fold, task.train, task.test_alpha, task.test_shapes, task.seed
        )
        return [row], []
    rows, skipped = _sweep(
        task, task.train, "samples", tuple(zip(task.orders, task.regions, strict=True))
    )
    if task.spline_regions:
        t0 = time.perf_counter()
        try:
            dense = distil_data(task.train, task.fit.seed)
        except FitError as e:
            return rows, skipped + [_skip(task, 1, r, "spline", e) for r in task.spline_regions]
        more, failed = _sweep(
            task, dense, "spline", ((1, task.spline_regions),), time.perf_counter() - t0
        )
        rows, skipped = rows + more, skipped + failed
    return rows, skipped


def run_study(
    data: FitData,
    config: StudyConfig,
    workers: int = 0,
    progress: Callable[[int, int], Any] | None = None,
    cluster: ClusterConfig | None = None,
) -> StudyResult:
    """Run the whole study on ``data``.

    Args:
        data: All samples (the table).
        config: What to compare.
        workers: Processes (0: one per core).
        progress: Called with (tasks done, tasks total).
        cluster: Run the tasks on this Dask cluster instead of local processes.
    """
    from pipeline.compute import resolve_workers

    fold = fold_of(data.alpha.shape[0], config.folds, config.seed)
    n_train = data.alpha.shape[0] - math.ceil(
        data.alpha.shape[0] / config.folds
    )  # smallest training set
    sweeps = {
        k: supported_regions(config.regions, n_train, k, data.alpha.shape[1]) for k in config.orders
    }
    orders = tuple(k for k in config.orders if sweeps[k] and "samples" in config.targets)
    check_peer_sizes(
        config.peers, config.spline_target, data.alpha.shape[0], data.alpha.shape[1], config.folds
    )
    tasks: list[_Task | _PeerTask] = []
    for k in range(config.folds):
        train = data.subset(np.flatnonzero(fold != k))
        test = np.random.default_rng([config.seed, k]).permutation(np.flatnonzero(fold == k))
        for peer in config.peers:  # the slowest tasks first
            tasks.append(
                _PeerTask(k, peer, train, data.alpha[test], data.shapes[test], config.fit.seed)
            )
        for partition in config.partitions:
            spline = config.spline_target and partition in BOX_PARTITIONS
            tasks.append(
                _Task(
                    fold=k,
                    partition=partition,
                    orders=orders,
                    regions=tuple(sweeps[o] for o in orders),
                    train=train,
                    test_alpha=data.alpha[test],
                    test_shapes=data.shapes[test],
                    fit=config.fit,
                    ik_samples=config.ik_samples,
                    ik_samples_iterative=config.ik_samples_iterative,
                    spline_regions=tuple(sorted(set(config.regions))) if spline else (),
                )
            )
    t0 = time.perf_counter()
    total = len(tasks)
    results = map_tasks(
        run_task,
        tasks,
        workers,
        (lambda done: progress(done, total)) if progress else None,
        cluster=cluster,
    )
    rows = [row for r, _ in results for row in r if row["partition"] not in PEERS]
    peers = [row for r, _ in results for row in r if row["partition"] in PEERS]
    skipped = [entry for _, failed in results for entry in failed]
    rows.sort(
        key=lambda r: (
            config.partitions.index(r["partition"]),
            TARGETS.index(r["target"]),
            r["order"],
            r["regions"],
            r["fold"],
        )
    )
    peers.sort(key=lambda r: (config.peers.index(r["partition"]), r["fold"]))
    return StudyResult(
        rows,
        skipped,
        time.perf_counter() - t0,
        resolve_workers(workers) if cluster is None else 0,
        peers,
    )
