"""The learning cube: the robot (virtual finger), its cameras and its motor board.

Names are loaded on first use (PEP 562), so importing a light module such as
``pipeline.rig.state`` or ``pipeline.rig.camera`` does not load the simulator: ``extract``
relies on that to prove that simulator truth never enters its code path.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "Camera": "pipeline.rig.camera",
    "CameraPose": "pipeline.rig.virtual_camera",
    "FingerSpec": "pipeline.rig.spec",
    "FingerState": "pipeline.rig.state",
    "GroundTruth": "pipeline.rig.finger",
    "Intrinsics": "pipeline.rig.camera",
    "MarkerLayout": "pipeline.rig.markers",
    "MarkerPose": "pipeline.rig.state",
    "MotorSpec": "pipeline.rig.motors",
    "RGBDFrame": "pipeline.rig.camera",
    "Scene": "pipeline.rig.scene",
    "SolverSettings": "pipeline.rig.spec",
    "VirtualCamera": "pipeline.rig.virtual_camera",
    "VirtualFinger": "pipeline.rig.finger",
    "aruco_detector": "pipeline.rig.scene",
    "load_cameras": "pipeline.rig.camera_setup",
    "load_finger": "pipeline.rig.finger",
    "load_reference_markers": "pipeline.rig.camera_setup",
    "show_finger": "pipeline.rig.camera_setup",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'pipeline.rig' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__)
