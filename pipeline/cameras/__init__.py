"""What every camera is, virtual or real: the interface ``record`` drives and ``extract``
reads, the Intel RealSense backend, and the markers the cameras measure.

Nothing here imports the simulator (:mod:`pipeline.rig`): the virtual cameras implement this
interface, not the other way round, and ``extract`` imports only this package (checked by
``tests/test_extract_isolation.py``). Names are loaded on first use (PEP 562), so
:mod:`pipeline.config` can take the distortion models from :mod:`.camera` without a cycle.

| module | what |
| --- | --- |
| :mod:`~pipeline.cameras.camera` | ``Camera`` protocol, ``RGBDFrame``, ``Intrinsics`` |
| :mod:`~pipeline.cameras.marker` | ``MarkerPose`` and the cube and marker frames |
| :mod:`~pipeline.cameras.aruco` | the ArUco dictionaries by name (``[rig.markers] dictionary``) |
| :mod:`~pipeline.cameras.realsense` | the pyrealsense2 backend: live devices and recordings |
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "ARUCO_DICTIONARIES": "pipeline.cameras.aruco",
    "DISTORTION_MODELS": "pipeline.cameras.camera",
    "Camera": "pipeline.cameras.camera",
    "Intrinsics": "pipeline.cameras.camera",
    "MarkerPose": "pipeline.cameras.marker",
    "aruco_dictionary": "pipeline.cameras.aruco",
    "RGBDFrame": "pipeline.cameras.camera",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'pipeline.cameras' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(list(globals()) + __all__)
