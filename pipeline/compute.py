"""Where parallel work runs: ``map_tasks`` over a local process pool.

A study (cross-validation folds, extraction chunks) is a list of independent tasks, each a
picklable value handed to a pure, top-level function. :func:`map_tasks` runs them on
``workers`` processes and returns the results in task order, so the output never depends on
scheduling. One worker (or one task) runs inline, without a pool. Each worker limits BLAS to
one thread, so W workers use W cores, and dies with its parent (Linux ``PR_SET_PDEATHSIG``), so
a killed stage leaves no orphaned workers behind. Given a :class:`~pipeline.cluster.ClusterConfig`, the
same tasks run on a Dask cluster instead (:mod:`pipeline.cluster`), with the same results.
Tasks run inline also limit BLAS to one thread, so one worker gives the same bits as two.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import TYPE_CHECKING, Any, TypeVar

from pipeline.errors import ConfigError

if TYPE_CHECKING:
    from pipeline.cluster import ClusterConfig

__all__ = ["resolve_workers", "map_tasks"]

T = TypeVar("T")
R = TypeVar("R")


def resolve_workers(workers: int) -> int:
    """Worker count: ``workers`` itself, or one per core for 0."""
    if workers < 0:
        raise ConfigError(f"[compute] workers must be >= 0 (0: one per core); got {workers}")
    return workers or os.cpu_count() or 1


def _single_threaded_blas() -> Any:
    """Limit BLAS to one thread (until the returned limiter's ``restore_original_limits``).

    Inline tasks run under it too: a multi-threaded BLAS sums in another order, and the last
    bits of a spline or Gaussian-process fit would then depend on the number of workers.
    """
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl comes with scikit-learn
        return contextlib.nullcontext()
    return threadpool_limits(1)


_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _die_with_parent(parent: int) -> None:
    """Ask Linux to SIGKILL this worker when its parent dies (no-op elsewhere)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):  # pragma: no cover - a libc without prctl
        return
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)


def _init_worker(parent: int) -> None:
    """Worker initializer: die with the ``parent`` process, limit BLAS to one thread."""
    _die_with_parent(parent)
    _single_threaded_blas()


def map_tasks(
    fn: Callable[[T], R],
    tasks: Sequence[T],
    workers: int = 0,
    progress: Callable[[int], Any] | None = None,
    *,
    cluster: ClusterConfig | None = None,
) -> list[R]:
    """Apply ``fn`` to every task, in parallel, and return the results in task order.

    Args:
        fn: A top-level (picklable) function without side effects.
        tasks: The tasks, each picklable.
        workers: Processes to use; 0 means one per core, 1 runs inline.
        progress: Called with the number of tasks finished so far, after each one.
        cluster: Run on this Dask cluster instead (``workers`` is then ignored).

    Raises:
        Whatever ``fn`` raised for the first failed task (in task order); the pool is shut
        down first. On a cluster, see :func:`pipeline.cluster.map_on_cluster`.
    """
    if cluster is not None:
        from pipeline.cluster import map_on_cluster

        return map_on_cluster(fn, tasks, cluster, progress)
    n = resolve_workers(workers)
    if n == 1 or len(tasks) <= 1:
        out = []
        with _single_threaded_blas():
            for i, task in enumerate(tasks):
                out.append(fn(task))
                if progress:
                    progress(i + 1)
        return out
    results: list[Any] = [None] * len(tasks)
    with ProcessPoolExecutor(
        max_workers=min(n, len(tasks)), initializer=_init_worker, initargs=(os.getpid(),)
    ) as pool:
        futures = {pool.submit(fn, task): i for i, task in enumerate(tasks)}
        errors: dict[int, BaseException] = {}
        for done, future in enumerate(as_completed(futures), start=1):
            i = futures[future]
            if future.cancelled():  # cancelled after an earlier failure: not an error of its own
                continue
            exc = future.exception()
            if exc is not None:
                errors[i] = exc
                for other in futures:
                    other.cancel()
            else:
                results[i] = future.result()
            if progress:
                progress(done)
        if errors:
            raise errors[min(errors)]
    return results
