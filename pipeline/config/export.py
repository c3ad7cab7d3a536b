"""``[export]``: how the IK bundle is written, parsed once.

The table as given is recorded in the bundle's provenance, with its hash.
"""

from __future__ import annotations

import copy
import json
from dataclasses import dataclass, field
from typing import Any

from pipeline._io import canonical_json
from pipeline.config.keys import default, keys_of
from pipeline.config.tables import check_keys
from pipeline.errors import ConfigError

__all__ = ["EXPORT_KEYS", "ExportConfig", "export_config"]

EXPORT_KEYS = keys_of("export")
"""The keys of ``[export]``."""


@dataclass(frozen=True)
class ExportConfig:
    """How a bundle is exported.

    Attributes:
        reach_tolerance_mm: Goals farther than this from the reachable set are reported
            unreachable by the bundle's solver [mm], > 0.
        text: The ``[export]`` table as given, canonical JSON (recorded in the bundle, with
            its hash; :attr:`params` is a fresh copy).
    """

    reach_tolerance_mm: float = default("export", "reach_tolerance_mm")
    text: str = field(default="{}", compare=False)

    @property
    def params(self) -> dict[str, Any]:
        """A fresh copy of the ``[export]`` table as given."""
        return json.loads(self.text)

    def __post_init__(self) -> None:
        if not self.reach_tolerance_mm > 0:
            raise ConfigError(
                f"[export] reach_tolerance_mm must be > 0; got {self.reach_tolerance_mm}"
            )


def export_config(table: dict[str, Any] | None) -> ExportConfig:
    """The :class:`ExportConfig` of the ``[export]`` table (None: every default).

    Raises:
        ConfigError: An unknown key, or a tolerance that is not positive.
    """
    table = copy.deepcopy(dict(table or {}))
    check_keys(table, EXPORT_KEYS, "export")
    tolerance = float(table.get("reach_tolerance_mm", default("export", "reach_tolerance_mm")))
    return ExportConfig(tolerance, canonical_json(table))
