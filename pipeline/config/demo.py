"""``[demo.strike]``: the ball-striking demo's settings, parsed once.

``[demo]`` only groups the demos' tables; each demo's settings are its own table.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from pipeline.config.keys import tables_of
from pipeline.config.tables import check_keys, from_table

if TYPE_CHECKING:
    from pipeline.demo.strike import StrikeConfig

__all__ = ["DEMO_TABLES", "strike_config"]

DEMO_TABLES = tables_of("demo")
"""The sub-tables of ``[demo]``, one per demo."""


def strike_config(params: dict[str, Any], **overrides: Any) -> StrikeConfig:
    """A :class:`~pipeline.demo.strike.StrikeConfig` from ``[demo.strike]`` (defaults when
    absent), with non-None command-line ``overrides``.

    Raises:
        ConfigError: An unknown table under ``[demo]``, unknown keys or bad values.
    """
    from pipeline.demo.strike import StrikeConfig  # the demo's module imports this one

    demo = params.get("demo", {})
    check_keys(demo, (), "demo", tables=DEMO_TABLES)
    return from_table(StrikeConfig, dict(demo.get("strike", {})), "demo.strike", **overrides)
