"""The colour camera's lens as OpenCV sees it: a 3x3 matrix and Brown-Conrady coefficients.

Extraction only ever needs two things from a camera model: the OpenCV form (for ``solvePnP``
and ``projectPoints``) and the undistorted normalised ray through a pixel. The recording stores
the model as a ``foxglove.CameraCalibration`` (``K`` row-major, ``D`` = k1, k2, p1, p2, k3 for
``plumb_bob``/``brown_conrady``, the same order as RealSense's Brown-Conrady model and OpenCV's
five-coefficient model). Undistortion inverts the forward model iteratively (``cv2.undistortPoints``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.errors import ExtractError

__all__ = ["Lens"]

_MODELS = ("plumb_bob", "brown_conrady", "rational_polynomial", "none", "")


@dataclass(frozen=True)
class Lens:
    """Pinhole intrinsics with optional distortion.

    Attributes:
        K: Camera matrix [px], shape (3, 3): fx, fy on the diagonal, (ppx, ppy) in the last column.
        dist: Distortion coefficients in OpenCV order (k1, k2, p1, p2, k3, ...), shape (D,).
        width: Image width [px].
        height: Image height [px].
    """

    K: np.ndarray
    dist: np.ndarray
    width: int
    height: int

    def __post_init__(self) -> None:
        K = np.array(self.K, dtype=np.float64).reshape(3, 3)
        dist = np.array(self.dist, dtype=np.float64).reshape(-1)
        if not (np.all(np.isfinite(K)) and K[0, 0] > 0 and K[1, 1] > 0 and K[2, 2] == 1.0):
            raise ExtractError(
                f"camera matrix must have positive focal lengths and K[2,2] = 1, got {K.tolist()}"
            )
        if dist.size not in (0, 4, 5, 8) or not np.all(np.isfinite(dist)):
            raise ExtractError(
                f"distortion must be 0, 4, 5 or 8 finite coefficients (OpenCV order), got {dist.tolist()}"
            )
        if self.width <= 0 or self.height <= 0:
            raise ExtractError(f"image size must be positive, got {self.width}x{self.height}")
        K.setflags(write=False)
        dist.setflags(write=False)
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "dist", dist)

    @classmethod
    def from_calibration(
        cls, K: list[float], D: list[float], model: str, width: int, height: int
    ) -> Lens:
        """Build from the fields of a ``foxglove.CameraCalibration`` message.

        Raises:
            ExtractError: The distortion model is not one OpenCV's undistortion handles.
        """
        if model not in _MODELS:
            raise ExtractError(
                f"camera_info distortion model {model!r} is not supported; expected one of {list(_MODELS[:3])}"
            )
        return cls(
            K=np.asarray(K, dtype=float),
            dist=np.asarray(D, dtype=float),
            width=int(width),
            height=int(height),
        )

    def pixel_rays(self, pixels: np.ndarray) -> np.ndarray:
        """Undistorted normalised image coordinates (x/z, y/z) of pixels.

        Args:
            pixels: Pixel coordinates (u, v) [px], shape (N, 2).

        Returns:
            Normalised coordinates, shape (N, 2).
        """
        pts = np.ascontiguousarray(pixels, dtype=np.float64).reshape(-1, 1, 2)
        if pts.shape[0] == 0:
            return np.zeros((0, 2))
        if self.dist.size == 0 or not np.any(self.dist):
            k = self.K
            out = np.empty((pts.shape[0], 2))
            out[:, 1] = (pts[:, 0, 1] - k[1, 2]) / k[1, 1]
            out[:, 0] = (pts[:, 0, 0] - k[0, 2] - k[0, 1] * out[:, 1]) / k[0, 0]
            return out
        criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 20, 1e-10)
        return cv2.undistortPoints(
            pts, self.K, self.dist, R=None, P=None, criteria=criteria
        ).reshape(-1, 2)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixels of camera-frame points, with distortion.

        Args:
            points: Points in the camera frame [m], shape (N, 3), z > 0.

        Returns:
            Pixel coordinates [px], shape (N, 2).
        """
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 1, 3)
        if pts.shape[0] == 0:
            return np.zeros((0, 2))
        img, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), self.K, self.dist)
        return img.reshape(-1, 2)
