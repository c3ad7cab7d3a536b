"""The Dask backend of :func:`pipeline.compute.map_tasks`: the same pure tasks on a running cluster.

The client connects to a ``dask.distributed`` scheduler (``tcp://HOST:PORT``), submits one
future per task and collects the results **in task order**, so what the client writes does not
depend on which worker ran what, or when. Everything stays on the client except the task
itself: the inputs are shipped with the task, the outputs come back and are written by the
caller. Workers import ``pipeline`` themselves, so they must run the same softik version.

Failure model:

- A worker that dies mid-task is noticed by the scheduler, and its tasks are run again on
  another worker (the scheduler's ``allowed-failures``, 3 by default); a task whose own code
  raises anything other than a :class:`~pipeline.errors.SoftIKError` is retried ``retries``
  times (``Client.submit(retries=...)``), which covers transient I/O on a shared filesystem.
- A :class:`~pipeline.errors.SoftIKError` raised by a task is a verdict on its input (a
  missing recording, a starved region), not bad luck, so it is not retried: it is returned
  to the client, named after the worker it happened on, and raised there.
- An unreachable scheduler is a :class:`~pipeline.errors.ClusterError` after
  ``connect_timeout_s``; a scheduler without workers one after ``worker_wait_s``.

Like the local pool, each task runs with BLAS limited to one thread, so a cluster run and a
local run reduce in the same order and give the same bits. Start workers with
``--nthreads 1`` (one task per process): the tasks are CPU-bound Python.

Reference: https://distributed.dask.org/en/stable/ (futures, ``as_completed``, resilience).
"""

from __future__ import annotations

import contextlib
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TypeVar
from urllib.parse import urlsplit

from pipeline.config.keys import default
from pipeline.errors import ClusterError, ConfigError, SoftIKError

__all__ = ["INSTALL_HINT", "ClusterConfig", "map_on_cluster"]

T = TypeVar("T")
R = TypeVar("R")

INSTALL_HINT = "pip install 'softik[cluster]'"
SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")


@dataclass(frozen=True)
class ClusterConfig:
    """Where and how to run tasks on a Dask cluster.

    Attributes:
        address: The scheduler, ``tcp://HOST:PORT`` (or ``tls://``, ``ws://``, ``wss://``, ``ucx://``).
        retries: Extra attempts for a task whose code failed unexpectedly (not a SoftIKError).
        connect_timeout_s: How long to try reaching the scheduler [s].
        worker_wait_s: How long to wait for the first worker to join [s].
    """

    address: str
    retries: int = default("compute", "retries")
    connect_timeout_s: float = default("compute", "connect_timeout")
    worker_wait_s: float = default("compute", "worker_wait")

    def __post_init__(self) -> None:
        parts = urlsplit(self.address)
        try:
            port = parts.port
        except ValueError:
            port = None
        if parts.scheme not in SCHEMES or not parts.hostname or port is None:
            raise ConfigError(
                f"scheduler address {self.address!r} is not a Dask scheduler URL; "
                f"expected tcp://HOST:PORT (as printed by `dask scheduler`)"
            )
        if self.retries < 0 or self.connect_timeout_s <= 0 or self.worker_wait_s <= 0:
            raise ConfigError(
                "[compute] retries must be >= 0 and connect_timeout, worker_wait > 0 [s]; "
                f"got {self.retries}, {self.connect_timeout_s}, {self.worker_wait_s}"
            )


def _distributed() -> Any:
    try:
        import distributed
    except ImportError as e:
        raise ClusterError(
            f"running on a Dask cluster needs dask.distributed, which is not installed ({e}); "
            f"install it with `{INSTALL_HINT}`, or run locally without --scheduler"
        ) from e
    return distributed


def _connect(config: ClusterConfig) -> Any:
    distributed = _distributed()
    try:
        client = distributed.Client(
            config.address, timeout=config.connect_timeout_s, set_as_default=False
        )
    except (OSError, TimeoutError) as e:
        raise ClusterError(
            f"no Dask scheduler answered at {config.address} within {config.connect_timeout_s:g} s "
            f"({type(e).__name__}); start one with `dask scheduler` and pass the address it prints "
            "to --scheduler (or [compute] scheduler)"
        ) from e
    try:
        client.wait_for_workers(1, timeout=config.worker_wait_s)
    except (OSError, TimeoutError) as e:
        client.close()
        raise ClusterError(
            f"the Dask scheduler at {config.address} has no workers after {config.worker_wait_s:g} s; "
            f"start some with `dask worker {config.address} --nthreads 1`"
        ) from e
    return client


@contextlib.contextmanager
def _one_blas_thread() -> Any:
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl comes with scikit-learn
        yield
        return
    with threadpool_limits(1):
        yield


def _on_worker(fn: Callable[[T], R], task: T) -> tuple[bool, Any, str]:
    """Run one task on a worker: (True, result, worker) or (False, SoftIKError, worker)."""
    from distributed import get_worker

    worker = get_worker().address
    with _one_blas_thread():
        try:
            return True, fn(task), worker
        except SoftIKError as e:
            return False, e, worker


def _named(error: SoftIKError, worker: str) -> SoftIKError:
    """The task's error, of the same type, with the worker it happened on in its message."""
    message = f"on worker {worker}: {error}"
    try:
        named = type(error)(message)
    except TypeError:  # a subclass with other constructor arguments
        named = ClusterError(message)
    return named


def map_on_cluster(
    fn: Callable[[T], R],
    tasks: Sequence[T],
    config: ClusterConfig,
    progress: Callable[[int], Any] | None = None,
) -> list[R]:
    """Apply ``fn`` to every task on the cluster and return the results in task order.

    Args:
        fn: A top-level function without side effects, importable on the workers.
        tasks: The tasks, each serialisable.
        config: The cluster.
        progress: Called with the number of tasks finished so far, as each finishes.

    Raises:
        ClusterError: The scheduler is unreachable or has no workers, ``distributed`` is not
            installed, or a task failed on every attempt (worker deaths or unexpected errors).
        SoftIKError: A task's own error (same type), naming the worker that raised it.
    """
    distributed = _distributed()
    if not tasks:
        return []
    client = _connect(config)
    run = uuid.uuid4().hex[:8]
    name = getattr(fn, "__name__", "task")
    try:
        futures = [
            client.submit(
                _on_worker, fn, task, key=f"softik-{name}-{run}-{i:06d}", retries=config.retries
            )
            for i, task in enumerate(tasks)
        ]
        index = {f.key: i for i, f in enumerate(futures)}
        results: list[Any] = [None] * len(tasks)
        for done, future in enumerate(distributed.as_completed(futures, loop=client.loop), start=1):
            i = index[future.key]
            try:
                ok, value, worker = future.result()
            except Exception as e:  # noqa: BLE001  (Dask's KilledWorker, a task's own bug)
                for f in futures:
                    f.cancel()
                why = (
                    "every worker that ran it died (out of memory?)"
                    if type(e).__name__ == "KilledWorker"
                    else f"on every attempt ({1 + config.retries})"
                )
                raise ClusterError(
                    f"task {i} of {len(tasks)} ({name}) failed on the cluster at {config.address}, "
                    f"{why}: {type(e).__name__}: {e}"
                ) from e
            if not ok:
                for f in futures:
                    f.cancel()
                raise _named(value, worker) from value
            results[i] = value
            if progress:
                progress(done)
        return results
    finally:
        client.close()
