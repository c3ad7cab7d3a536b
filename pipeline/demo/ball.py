"""Finding a coloured ball in RGB-D frames: colour segmentation, depth, a sphere fit in the cube frame.

1. **Segment.** A pixel is the ball's when its chromaticity (r, g, b) / (r + g + b) is within
   ``chroma_tolerance`` of the ball colour's (shading changes brightness, not chromaticity)
   and it is bright enough; the largest connected blob is kept and eroded by ``erode_px`` so
   that silhouette pixels, where depth mixes ball and background, stay out.
2. **Deproject.** Its valid depth pixels become camera-frame points (the camera's intrinsics
   and distortion), and the camera's pose (:mod:`pipeline.demo.cameras`) takes them into
   the cube frame. Points from every camera are pooled.
3. **Fit.** The centre c of a sphere of the known radius r minimises Σ ρ(‖p − c‖ − r) with a
   Huber loss ρ (scale 1 mm) over the points, starting from their centroid pushed r away from
   the cameras (they only see the near cap).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from pipeline.cameras.camera import RGBDFrame
from pipeline.errors import CameraError, ConfigError

__all__ = ["BallLook", "BallDetection", "segment_ball", "detect_ball"]


@dataclass(frozen=True)
class BallLook:
    """What the ball looks like.

    Attributes:
        radius: Radius [m] (the ball's known size).
        color: Its linear RGB albedo in [0, 255] (only the chromaticity matters).
        chroma_tolerance: Largest chromaticity distance of a ball pixel.
        min_brightness: Darker pixels (sum of RGB) are ignored.
        erode_px: Erosion of the blob before depth is used [px].
        min_pixels: Fewer depth points than this in all cameras together is no detection.
    """

    radius: float = 0.010
    color: tuple[float, float, float] = (40.0, 190.0, 70.0)
    chroma_tolerance: float = 0.08
    min_brightness: float = 90.0
    erode_px: int = 2
    min_pixels: int = 30

    def __post_init__(self) -> None:
        if not self.radius > 0 or not sum(self.color) > 0:
            raise ConfigError(
                f"ball radius must be > 0 [m] and its colour not black; got {self.radius}, {self.color}"
            )
        if not 0 < self.chroma_tolerance < 1 or self.erode_px < 0 or self.min_pixels < 4:
            raise ConfigError(
                "ball chroma_tolerance must be in (0, 1), erode_px >= 0 and min_pixels >= 4"
            )

    @property
    def chroma(self) -> np.ndarray:
        """The ball colour's chromaticity, shape (3,)."""
        c = np.asarray(self.color, dtype=float)
        return c / c.sum()


@dataclass(frozen=True, eq=False)
class BallDetection:
    """A ball found in the frames.

    Attributes:
        center: Estimated centre [m], cube frame, shape (3,).
        rms_mm: RMS distance of the used points from the fitted sphere [mm].
        points: Depth points used, per camera.
        pixels: Centroid (u, v) of the ball's blob per camera [px], NaN where not seen, shape (C, 2).
    """

    center: np.ndarray
    rms_mm: float
    points: tuple[int, ...]
    pixels: np.ndarray


def segment_ball(rgb: np.ndarray, look: BallLook) -> np.ndarray:
    """The ball's pixels (largest matching blob, eroded), bool, shape (H, W)."""
    c = rgb.astype(np.float32)
    total = c.sum(axis=2)
    chroma = c / np.maximum(total, 1.0)[..., None]
    close = np.linalg.norm(chroma - look.chroma.astype(np.float32), axis=2) < look.chroma_tolerance
    mask = (close & (total >= look.min_brightness)).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if count <= 1:
        return np.zeros(mask.shape, dtype=bool)
    biggest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    blob = (labels == biggest).astype(np.uint8)
    if look.erode_px:
        blob = cv2.erode(blob, np.ones((3, 3), np.uint8), iterations=look.erode_px)
    return blob.astype(bool)


def _fit_sphere(points: np.ndarray, radius: float, start: np.ndarray) -> tuple[np.ndarray, float]:
    from scipy.optimize import least_squares

    def resid(c: np.ndarray) -> np.ndarray:
        return np.linalg.norm(points - c, axis=1) - radius

    out = least_squares(resid, start, loss="huber", f_scale=1e-3, x_scale=1e-3)
    r = resid(out.x)
    return out.x, float(np.sqrt(np.mean(r**2)) * 1e3)


def detect_ball(frames: Sequence[RGBDFrame], poses: Sequence[Any], look: BallLook) -> BallDetection:
    """Find the ball in one frame per camera (see the module docstring).

    Args:
        frames: One frame per camera.
        poses: Each camera's pose, same order (``to_cube(points)`` and ``position`` [m]; see
            :func:`pipeline.demo.cameras.register_cameras`).
        look: The ball's size and colour.

    Raises:
        CameraError: Too few ball pixels with depth in all cameras together.
    """
    clouds, counts, pixels, towards = [], [], [], []
    for frame, pose in zip(frames, poses, strict=True):
        mask = segment_ball(frame.color, look) & (frame.depth > 0)
        v, u = np.nonzero(mask)
        counts.append(int(u.size))
        if not u.size:
            pixels.append((np.nan, np.nan))
            continue
        uv = np.column_stack([u, v]).astype(float)
        pts = pose.to_cube(frame.intrinsics.deproject(uv, frame.depth_m()[v, u]))
        clouds.append(pts)
        pixels.append((float(u.mean()), float(v.mean())))
        towards.append(pts.mean(axis=0) - pose.position)
    if sum(counts) < look.min_pixels:
        raise CameraError(
            f"no ball found: {sum(counts)} ball pixels with depth in {len(frames)} camera(s) (need "
            f"{look.min_pixels}); check the ball colour in [demo.strike] and that a camera sees it"
        )
    cloud = np.concatenate(clouds)
    away = np.mean([t / np.linalg.norm(t) for t in towards], axis=0)
    start = cloud.mean(axis=0) + look.radius * away / np.linalg.norm(away)
    center, rms = _fit_sphere(cloud, look.radius, start)
    return BallDetection(center, rms, tuple(counts), np.array(pixels, dtype=float))
