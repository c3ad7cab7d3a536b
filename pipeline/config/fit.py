"""``[fit]``: the settings every fit of local models shares (ridge, borrowing, selector).

The command line adds the choice of a model (order, partition, regions, target); together
they make the :class:`~pipeline.models.fit.FitConfig` a fit runs with. The table itself, as
given, is recorded with each model (and its hash decides whether the model is up to date):
a :class:`FitTable` holds it, read-only, and makes the config of each model choice.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from pipeline._io import canonical_json
from pipeline.config.keys import keys_of
from pipeline.config.tables import check_keys
from pipeline.models.fit import FitConfig

__all__ = ["FIT_KEYS", "FitTable", "config_from_params", "fit_table"]

FIT_KEYS = keys_of("fit")
"""The keys of ``[fit]``."""


def config_from_params(fit_params: dict[str, Any], **choice: Any) -> FitConfig:
    """A :class:`FitConfig` from the ``[fit]`` params table and the command-line choice.

    Raises:
        ConfigError: An unknown key in ``[fit]``, or a value the config refuses.
    """
    check_keys(fit_params, FIT_KEYS, "fit")
    return FitConfig(**{**{k: fit_params[k] for k in FIT_KEYS if k in fit_params}, **choice})


@dataclass(frozen=True)
class FitTable:
    """The ``[fit]`` table: the settings every fit shares, kept as given.

    Attributes:
        text: The table as canonical JSON (what a model records, with its hash).
    """

    text: str = "{}"

    @property
    def params(self) -> dict[str, Any]:
        """A fresh copy of the table as given."""
        return json.loads(self.text)

    def config(self, **choice: Any) -> FitConfig:
        """The :class:`FitConfig` of a model ``choice`` (``order``, ``partition``, ``regions``,
        ...) with these settings.

        Raises:
            ConfigError: A value the config refuses.
        """
        return config_from_params(self.params, **choice)


def fit_table(table: dict[str, Any] | None) -> FitTable:
    """The :class:`FitTable` of the ``[fit]`` table (None: every default).

    Raises:
        ConfigError: An unknown key in ``[fit]``.
    """
    table = dict(table or {})
    check_keys(table, FIT_KEYS, "fit")
    return FitTable(canonical_json(table))
