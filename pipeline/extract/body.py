"""What the rig's build says about the robot: where it is clamped, how long, thick and coloured.

These are facts of the design, like the markers' printed size, read from the parameters the
recording was made with. They bound where the robot can be: :func:`image_roi` projects that
region into a registered camera, so marker detection searches only the part of the frame the
robot can appear in, and ``centerline`` mode uses the radius and colour to segment it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.cameras.camera import Intrinsics
from pipeline.extract.registration import CameraRegistration

__all__ = ["Body", "image_roi"]


@dataclass(frozen=True)
class Body:
    """The robot and the cube, as built.

    Attributes:
        base: Clamped base of the backbone [m], cube frame, shape (3,).
        length: Length of the robot from its base [m].
        radius: Outer radius of the robot [m].
        color: The robot's RGB albedo, shape (3,).
        cube_lower: Lower corner of the cube's inside [m], shape (3,).
        cube_upper: Upper corner [m], shape (3,).
    """

    base: tuple[float, float, float]
    length: float
    radius: float
    color: tuple[float, float, float]
    cube_lower: tuple[float, float, float]
    cube_upper: tuple[float, float, float]


def image_roi(
    body: Body, reg: CameraRegistration, lens: Intrinsics, margin_m: float = 0.015, pad_px: int = 12
) -> tuple[int, int, int, int]:
    """Pixel box (x0, y0, x1, y1) holding every point within reach of the robot's base.

    The reach is a sphere of radius ``length + margin_m`` about the base, clipped to the cube;
    its projection (points in front of the camera) is padded by ``pad_px``. The whole frame
    when the sphere reaches behind the camera.
    """
    g = np.linspace(-1.0, 1.0, 9)
    dirs = np.stack(np.meshgrid(g, g, g), axis=-1).reshape(-1, 3)
    dirs = dirs[np.linalg.norm(dirs, axis=1) > 0]
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    pts = np.asarray(body.base) + (body.length + margin_m) * np.vstack([dirs, np.zeros((1, 3))])
    pts = np.clip(pts, body.cube_lower, body.cube_upper)
    cam = (pts - reg.position) @ reg.rotation  # (n, 3), camera frame
    if np.any(cam[:, 2] < 0.01):
        return 0, 0, lens.width, lens.height
    px = lens.project(cam)
    x0, y0 = np.floor(px.min(axis=0)).astype(int) - pad_px
    x1, y1 = np.ceil(px.max(axis=0)).astype(int) + pad_px
    return max(int(x0), 0), max(int(y0), 0), min(int(x1), lens.width), min(int(y1), lens.height)
