"""The learning cube: the robot (virtual finger), its cameras and its motor board.

Names are loaded on first use (PEP 562), so importing a light module such as
``pipeline.rig.state`` does not load the simulator: ``extract`` relies on that to prove that
simulator truth never enters its code path.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "FingerSpec": "pipeline.rig.spec",
    "FingerState": "pipeline.rig.state",
    "GroundTruth": "pipeline.rig.finger",
    "MarkerLayout": "pipeline.rig.markers",
    "MarkerPose": "pipeline.rig.state",
    "MotorSpec": "pipeline.rig.motors",
    "SolverSettings": "pipeline.rig.spec",
    "VirtualFinger": "pipeline.rig.finger",
    "load_finger": "pipeline.rig.finger",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'pipeline.rig' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__)
