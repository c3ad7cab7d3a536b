"""The learning cube: the robot (virtual finger), its cameras and its motor board.

The camera interface every camera implements (frames, intrinsics, marker poses, the
RealSense backend) is not here but in :mod:`pipeline.cameras`, which imports nothing of this
package: ``extract`` depends on that alone. Names are loaded on first use (PEP 562).
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "CameraPose": "pipeline.rig.virtual_camera",
    "FingerSpec": "pipeline.rig.spec",
    "FingerState": "pipeline.rig.state",
    "GroundTruth": "pipeline.rig.finger",
    "MarkerLayout": "pipeline.rig.markers",
    "MotorSpec": "pipeline.rig.motors",
    "Scene": "pipeline.rig.scene",
    "SolverSettings": "pipeline.rig.spec",
    "VirtualCamera": "pipeline.rig.virtual_camera",
    "VirtualFinger": "pipeline.rig.finger",
    "aruco_detector": "pipeline.rig.scene",
    "load_cameras": "pipeline.rig.camera_setup",
    "load_finger": "pipeline.rig.finger",
    "show_finger": "pipeline.rig.camera_setup",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'pipeline.rig' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__)
