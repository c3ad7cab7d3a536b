"""The one camera interface: an RGB-D frame, the colour intrinsics, and a ``capture()`` method.

Both backends (the virtual camera and a RealSense device) deliver :class:`RGBDFrame` objects
with depth already aligned to the colour image, so one pixel (u, v) has a colour and a depth,
and :class:`Intrinsics` maps between pixels and 3-D points in the colour camera's optical
frame (x right, y down, z forward, metres).

The intrinsics follow librealsense's ``rs2_intrinsics`` (``rsutil.h``): principal point
``ppx, ppy`` and focal lengths ``fx, fy`` in pixels, a distortion ``model`` and five
``coeffs`` (k1, k2, p1, p2, k3). ``brown_conrady`` is OpenCV's model (so
:meth:`Intrinsics.camera_matrix` and :meth:`Intrinsics.dist_coeffs` feed ``cv2.solvePnP``
directly); ``modified_brown_conrady`` applies the tangential terms after the radial ones;
``inverse_brown_conrady`` applies the Brown-Conrady formula when deprojecting. Inverse
mappings are solved by fixed-point iteration, as librealsense does.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

__all__ = ["DISTORTION_MODELS", "Intrinsics", "RGBDFrame", "Camera"]

DISTORTION_MODELS = ("none", "brown_conrady", "modified_brown_conrady", "inverse_brown_conrady")
_ITERATIONS = 20


def _brown(
    x: np.ndarray, y: np.ndarray, c: np.ndarray, modified: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Apply Brown-Conrady distortion to normalised coordinates (librealsense's formulas)."""
    r2 = x * x + y * y
    f = 1.0 + c[0] * r2 + c[1] * r2 * r2 + c[4] * r2 * r2 * r2
    xf, yf = x * f, y * f
    if modified:
        x, y = xf, yf
    dx = xf + 2.0 * c[2] * x * y + c[3] * (r2 + 2.0 * x * x)
    dy = yf + 2.0 * c[3] * x * y + c[2] * (r2 + 2.0 * y * y)
    return dx, dy


def _unbrown(xd: np.ndarray, yd: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Invert :func:`_brown` (OpenCV ordering) by fixed-point iteration."""
    x, y = xd.copy(), yd.copy()
    for _ in range(_ITERATIONS):
        r2 = x * x + y * y
        icdist = 1.0 / (1.0 + ((c[4] * r2 + c[1]) * r2 + c[0]) * r2)
        delta_x = 2.0 * c[2] * x * y + c[3] * (r2 + 2.0 * x * x)
        delta_y = 2.0 * c[3] * x * y + c[2] * (r2 + 2.0 * y * y)
        x = (xd - delta_x) * icdist
        y = (yd - delta_y) * icdist
    return x, y


@dataclass(frozen=True)
class Intrinsics:
    """Colour-camera intrinsics as RealSense reports them (``rs2_intrinsics``).

    Attributes:
        width: Image width [px].
        height: Image height [px].
        fx: Focal length along x [px].
        fy: Focal length along y [px].
        ppx: Principal point x [px] (pixel centres at integer coordinates).
        ppy: Principal point y [px].
        model: Distortion model, one of :data:`DISTORTION_MODELS`.
        coeffs: Distortion coefficients (k1, k2, p1, p2, k3).
    """

    width: int
    height: int
    fx: float
    fy: float
    ppx: float
    ppy: float
    model: str = "none"
    coeffs: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if int(self.width) <= 0 or int(self.height) <= 0:
            raise ValueError(f"Intrinsics size must be positive, got {self.width}x{self.height}")
        if not (self.fx > 0 and self.fy > 0 and np.isfinite(self.ppx) and np.isfinite(self.ppy)):
            raise ValueError(f"Intrinsics need fx, fy > 0 and finite ppx, ppy; got {self}")
        if self.model not in DISTORTION_MODELS:
            raise ValueError(
                f"distortion model {self.model!r} unknown; choose one of {DISTORTION_MODELS}"
            )
        coeffs = tuple(float(c) for c in self.coeffs)
        if len(coeffs) != 5 or not all(np.isfinite(coeffs)):
            raise ValueError(
                f"Intrinsics.coeffs must be 5 finite numbers (k1, k2, p1, p2, k3), got {self.coeffs}"
            )
        object.__setattr__(self, "coeffs", coeffs)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))

    @property
    def distorted(self) -> bool:
        """True when the model has a non-zero coefficient."""
        return self.model != "none" and any(c != 0.0 for c in self.coeffs)

    def camera_matrix(self) -> np.ndarray:
        """OpenCV camera matrix K, shape (3, 3)."""
        return np.array([[self.fx, 0.0, self.ppx], [0.0, self.fy, self.ppy], [0.0, 0.0, 1.0]])

    def dist_coeffs(self) -> np.ndarray:
        """OpenCV distortion vector (k1, k2, p1, p2, k3), shape (5,).

        Raises:
            ValueError: The model is not one OpenCV shares (modified/inverse Brown-Conrady with
                non-zero coefficients); use :meth:`project` and :meth:`deproject` instead.
        """
        if self.distorted and self.model != "brown_conrady":
            raise ValueError(
                f"OpenCV has no {self.model!r} model; use Intrinsics.project/deproject"
            )
        return np.array(self.coeffs if self.distorted else (0.0,) * 5)

    def distort(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Map ideal normalised coordinates (X/Z, Y/Z) to distorted ones, any equal shapes."""
        c = np.asarray(self.coeffs)
        if not self.distorted:
            return x, y
        if self.model == "inverse_brown_conrady":
            return _unbrown(x, y, c)
        return _brown(x, y, c, modified=self.model == "modified_brown_conrady")

    def undistort(self, xd: np.ndarray, yd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Map distorted normalised coordinates back to ideal ones (inverse of :meth:`distort`)."""
        c = np.asarray(self.coeffs)
        if not self.distorted:
            return xd, yd
        if self.model == "inverse_brown_conrady":
            return _brown(xd, yd, c, modified=False)
        if self.model == "brown_conrady":
            return _unbrown(xd, yd, c)
        x, y = xd.copy(), yd.copy()  # modified model: generic fixed point on the forward map
        for _ in range(_ITERATIONS):
            fx, fy = _brown(x, y, c, modified=True)
            x, y = x + (xd - fx), y + (yd - fy)
        return x, y

    def project(self, points: np.ndarray) -> np.ndarray:
        """Pixels of 3-D points in the camera's optical frame.

        Args:
            points: Points [m], camera frame (z forward), shape (N, 3) or (3,).

        Returns:
            Pixel coordinates (u, v) [px], shape (N, 2) or (2,).
        """
        p = np.asarray(points, dtype=float)
        x, y = self.distort(p[..., 0] / p[..., 2], p[..., 1] / p[..., 2])
        return np.stack([x * self.fx + self.ppx, y * self.fy + self.ppy], axis=-1)

    def pixel_rays(self, pixels: np.ndarray) -> np.ndarray:
        """Ideal normalised rays (X/Z, Y/Z) through pixels, shape (..., 2) from (..., 2) [px]."""
        px = np.asarray(pixels, dtype=float)
        x, y = self.undistort((px[..., 0] - self.ppx) / self.fx, (px[..., 1] - self.ppy) / self.fy)
        return np.stack([x, y], axis=-1)

    def deproject(self, pixels: np.ndarray, depth: np.ndarray | float) -> np.ndarray:
        """3-D points at pixels with depth z (``rs2_deproject_pixel_to_point``).

        Args:
            pixels: Pixel coordinates (u, v) [px], shape (N, 2) or (2,).
            depth: Depth z along the optical axis [m] (not range), shape (N,) or scalar.

        Returns:
            Points [m], camera frame, shape (N, 3) or (3,).
        """
        r = self.pixel_rays(pixels)
        z = np.asarray(depth, dtype=float)
        return np.stack(
            [r[..., 0] * z, r[..., 1] * z, np.broadcast_to(z, r[..., 0].shape)], axis=-1
        )

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Intrinsics:
        """Rebuild from :meth:`to_dict` output (e.g. a snapshot's JSON or a recording's metadata)."""
        try:
            return cls(
                width=int(d["width"]),
                height=int(d["height"]),
                fx=float(d["fx"]),
                fy=float(d["fy"]),
                ppx=float(d["ppx"]),
                ppy=float(d["ppy"]),
                model=str(d.get("model", "none")),
                coeffs=tuple(d.get("coeffs", (0.0,) * 5)),
            )
        except (KeyError, TypeError) as e:
            raise ValueError(
                f"intrinsics need width, height, fx, fy, ppx, ppy (model, coeffs); got {d!r}"
            ) from e

    def to_dict(self) -> dict[str, object]:
        """JSON-ready fields, named as in ``rs2_intrinsics``."""
        return {
            "width": self.width,
            "height": self.height,
            "fx": self.fx,
            "fy": self.fy,
            "ppx": self.ppx,
            "ppy": self.ppy,
            "model": self.model,
            "coeffs": list(self.coeffs),
        }


@dataclass(frozen=True, eq=False)
class RGBDFrame:
    """One colour image and its aligned depth image from one camera.

    Attributes:
        color: RGB image, uint8, shape (H, W, 3).
        depth: Depth aligned to ``color``, uint16, shape (H, W); 0 means no measurement.
        depth_scale: Metres per depth unit (z [m] = depth * depth_scale).
        intrinsics: Colour intrinsics (depth is aligned to colour, so they hold for both).
        serial: Serial number of the device.
        frame_number: The device's frame counter.
        timestamp: Capture time [s] in ``timestamp_domain``.
        timestamp_domain: ``hardware_clock``, ``system_time`` or ``global_time`` (RealSense),
            or ``simulation`` (virtual rig).
    """

    color: np.ndarray
    depth: np.ndarray
    depth_scale: float
    intrinsics: Intrinsics
    serial: str
    frame_number: int
    timestamp: float
    timestamp_domain: str

    def __post_init__(self) -> None:
        h, w = self.intrinsics.height, self.intrinsics.width
        if self.color.dtype != np.uint8 or self.color.shape != (h, w, 3):
            raise ValueError(
                f"RGBDFrame.color must be uint8 ({h}, {w}, 3), got {self.color.dtype} {self.color.shape}"
            )
        if self.depth.dtype != np.uint16 or self.depth.shape != (h, w):
            raise ValueError(
                f"RGBDFrame.depth must be uint16 ({h}, {w}), got {self.depth.dtype} {self.depth.shape}"
            )
        if not self.depth_scale > 0:
            raise ValueError(
                f"RGBDFrame.depth_scale must be positive [m/unit], got {self.depth_scale}"
            )
        for name in ("color", "depth"):
            arr = np.ascontiguousarray(getattr(self, name))
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def depth_m(self) -> np.ndarray:
        """Depth in metres, float64, shape (H, W); NaN where there is no measurement."""
        z = self.depth.astype(float) * self.depth_scale
        z[self.depth == 0] = np.nan
        return z


@runtime_checkable
class Camera(Protocol):
    """What ``record`` needs from a camera, virtual or real."""

    serial: str

    @property
    def intrinsics(self) -> Intrinsics:
        """Colour intrinsics of the frames :meth:`capture` returns."""
        ...

    @property
    def depth_scale(self) -> float:
        """Metres per depth unit."""
        ...

    def capture(self) -> RGBDFrame:
        """Return the next frame (blocks until it is there)."""
        ...

    def close(self) -> None:
        """Release the device."""
        ...
