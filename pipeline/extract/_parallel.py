"""Ordered parallel map over worker processes (until the shared execution layer lands)."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any

__all__ = ["map_ordered"]


def map_ordered(
    fn: Callable[..., Any], tasks: Sequence[tuple[Any, ...]], workers: int = 0
) -> Iterator[Any]:
    """Yield ``fn(*task)`` for every task, in task order, on ``workers`` processes (0 = all cores)."""
    n = workers or os.cpu_count() or 1
    if n == 1 or len(tasks) <= 1:
        for t in tasks:
            yield fn(*t)
        return
    with ProcessPoolExecutor(max_workers=min(n, len(tasks))) as pool:
        futures = [pool.submit(fn, *t) for t in tasks]
        for f in futures:
            yield f.result()
