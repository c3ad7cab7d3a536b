"""``[fit]``: the settings every fit of local models shares (ridge, borrowing, selector).

The command line adds the choice of a model (order, partition, regions, target); together
they make the :class:`~pipeline.models.fit.FitConfig` a fit runs with. The table itself, as
given, is recorded with each model (and its hash decides whether the model is up to date).
"""

from __future__ import annotations

from typing import Any

from pipeline.config.keys import keys_of
from pipeline.config.tables import check_keys
from pipeline.models.fit import FitConfig

__all__ = ["FIT_KEYS", "config_from_params"]

FIT_KEYS = keys_of("fit")
"""The keys of ``[fit]``."""


def config_from_params(fit_params: dict[str, Any], **choice: Any) -> FitConfig:
    """A :class:`FitConfig` from the ``[fit]`` params table and the command-line choice.

    Raises:
        ConfigError: An unknown key in ``[fit]``, or a value the config refuses.
    """
    check_keys(fit_params, FIT_KEYS, "fit")
    return FitConfig(**{**{k: fit_params[k] for k in FIT_KEYS if k in fit_params}, **choice})
