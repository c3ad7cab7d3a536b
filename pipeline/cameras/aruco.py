"""The ArUco dictionaries OpenCV predefines, by name: the markers' one physical fact of kind.

Which dictionary the robot's and the cube's markers are printed from is one parameter,
``[rig.markers] dictionary``; the renderer draws the markers from it and ``extract`` decodes
them with it. The names are OpenCV's ``cv2.aruco.DICT_*`` constants (opencv-contrib 4.7 and
later, checked against the installed OpenCV by ``tests/test_aruco_dictionary.py``); OpenCV is
loaded only when a dictionary is built, so :mod:`pipeline.config` can list the names cheaply.
"""

from __future__ import annotations

from typing import Any

from pipeline.errors import ConfigError

__all__ = ["ARUCO_DICTIONARIES", "aruco_dictionary"]

ARUCO_DICTIONARIES = (
    *(f"DICT_{n}X{n}_{k}" for n in (4, 5, 6, 7) for k in (50, 100, 250, 1000)),
    "DICT_ARUCO_ORIGINAL",
    "DICT_APRILTAG_16h5",
    "DICT_APRILTAG_25h9",
    "DICT_APRILTAG_36h10",
    "DICT_APRILTAG_36h11",
    "DICT_ARUCO_MIP_36h12",
)
"""The names ``[rig.markers] dictionary`` accepts: OpenCV's predefined dictionaries."""


def aruco_dictionary(name: str) -> Any:
    """The predefined OpenCV ArUco dictionary called ``name`` (e.g. ``"DICT_4X4_50"``).

    Raises:
        ConfigError: OpenCV has no such dictionary (the message lists the names).
    """
    import cv2

    code = getattr(cv2.aruco, name, None) if name in ARUCO_DICTIONARIES else None
    if not isinstance(code, int):
        raise ConfigError(
            f"[rig.markers] dictionary = {name!r} is not an OpenCV ArUco dictionary; "
            f"use one of {list(ARUCO_DICTIONARIES)}"
        )
    return cv2.aruco.getPredefinedDictionary(code)
