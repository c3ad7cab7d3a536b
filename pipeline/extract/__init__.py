"""extract: shape vectors from MCAP recordings (marker detection, registration, fusion).

The stage reads a recording sample by sample, registers every camera in the cube frame from
the reference markers on the cube's walls, finds the robot's markers in every frame, turns
them into 3-D points with depth and PnP, fuses them across frames and cameras, and writes the
shared shape table (:mod:`pipeline.table`). Simulator ground truth never enters this package.

Names are loaded on first use, so ``import pipeline.extract`` stays light.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "ExtractSummary": "pipeline.extract.stage",
    "run_extract": "pipeline.extract.stage",
    "Settings": "pipeline.extract.tasks",
    "index_recording": "pipeline.recording.index",
    "iter_samples": "pipeline.recording.reader",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'pipeline.extract' has no attribute {name!r}")
