"""A rich progress bar on stderr for long runs (record, extract, validate, evaluate), or nothing when quiet."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

__all__ = ["Bar", "progress_bar"]


class Bar:
    """Adds tasks to a shared rich progress display (or to none)."""

    def __init__(self, progress: object | None) -> None:
        self._progress = progress

    def task(self, description: str, total: int, done: int = 0) -> Callable[[], None]:
        """A new task, ``done`` of ``total`` already finished (a resumed run); returns the
        function that advances it by one."""
        if self._progress is None:
            return lambda: None
        task_id = self._progress.add_task(description, total=total, completed=done)
        return lambda: self._progress.advance(task_id)

    def counter(self, description: str, total: int | None = None) -> Callable[[int, int], None]:
        """A new task; returns the function ``(done, total)`` that sets how far it has come."""
        if self._progress is None:
            return lambda done, total: None
        task_id = self._progress.add_task(description, total=total)
        return lambda done, total: self._progress.update(task_id, completed=done, total=total)


@contextmanager
def progress_bar(quiet: bool) -> Iterator[Bar]:
    """A progress display on stderr for the duration of the block (none when ``quiet``)."""
    if quiet:
        yield Bar(None)
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    columns = (
        TextColumn("{task.description:<14}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
    )
    with Progress(*columns, console=Console(stderr=True), transient=False) as progress:
        yield Bar(progress)
