"""Read-only nested values, for the parameters a frozen config carries to record.

:func:`frozen` makes nested dicts and lists read-only (:class:`ReadOnlyDict`, tuples) and
:func:`thawed` gives a fresh copy as dicts and lists. Unlike canonical JSON text (what
:class:`~pipeline.config.fit.FitTable` keeps), it keeps integer keys and the keys' order, so
``json.dumps`` (and :func:`~pipeline.config.tables.params_hash`) of the frozen value and of
the original give the same bytes.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NoReturn

__all__ = ["ReadOnlyDict", "frozen", "thawed"]


class ReadOnlyDict(dict):  # type: ignore[type-arg]
    """A dict that refuses every change (``json`` writes it as the dict it holds)."""

    def _refuse(self, *args: Any, **kwargs: Any) -> NoReturn:
        raise TypeError(f"{type(self).__name__} is read-only; change a thawed() copy")

    __setitem__ = __delitem__ = __ior__ = _refuse
    clear = pop = popitem = setdefault = update = _refuse

    def __reduce__(self) -> tuple[type, tuple[dict[Any, Any]]]:  # pickled and copied whole
        return ReadOnlyDict, (dict(self),)


def frozen(value: Any) -> Any:
    """``value`` read-only: each mapping a :class:`ReadOnlyDict`, each list a tuple (nested)."""
    if isinstance(value, Mapping):
        return ReadOnlyDict({k: frozen(v) for k, v in value.items()})
    if isinstance(value, list | tuple):
        return tuple(frozen(v) for v in value)
    return value


def thawed(value: Any) -> Any:
    """A fresh copy of ``value`` as dicts and lists (the same keys, in the same order)."""
    if isinstance(value, Mapping):
        return {k: thawed(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [thawed(v) for v in value]
    return value
