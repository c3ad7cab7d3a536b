"""The execution layer: ordered, deterministic results, inline or on a pool."""

from __future__ import annotations

import pytest

from pipeline.compute import map_tasks, resolve_workers
from pipeline.errors import ConfigError, FitError


def _square(x: int) -> int:
    return x * x


def _fail_on_three(x: int) -> int:
    if x == 3:
        raise FitError("three")
    return x


@pytest.mark.parametrize("workers", [1, 2])
def test_results_come_back_in_task_order(workers):
    """Inline and pooled runs return the same list, in task order, and report progress."""
    seen = []
    assert map_tasks(_square, list(range(12)), workers=workers, progress=seen.append) == [
        i * i for i in range(12)
    ]
    assert seen[-1] == 12 and len(seen) == 12


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failing_task_raises_its_error(workers):
    """The task's own exception reaches the caller."""
    with pytest.raises(FitError, match="three"):
        map_tasks(_fail_on_three, [1, 2, 3, 4], workers=workers)


def test_worker_count_is_checked():
    """0 means one per core; a negative count is a ConfigError."""
    assert resolve_workers(0) >= 1 and resolve_workers(3) == 3
    with pytest.raises(ConfigError):
        resolve_workers(-1)
