"""One marker's 3-D centre and normal in the camera frame, from aligned depth and from its size.

Two independent estimates are fused per detection:

1. **Depth.** The valid depth pixels inside the marker's quad (shrunk towards its centre so that
   edge and flying pixels stay out) are deprojected with the colour intrinsics and distortion.
   A planar marker satisfies 1/z = a·x + b·y + c in normalised coordinates (x, y), so after
   rejecting outliers by their median absolute deviation from the median depth, a least-squares
   plane in that form is fitted; its value on the centre ray is the marker's depth and
   (a, b, c) its normal. On a flat, fronto-parallel marker this is the robust median depth; on a
   tilted one it removes the tilt bias a plain median would keep.
2. **PnP.** ``solvePnP`` with ``SOLVEPNP_IPPE_SQUARE`` on the four corners and the marker's known
   side (Collins & Bartoli, "Infinitesimal plane-based pose estimation", IJCV 109, 2014). Of the
   two IPPE poses the one whose normal agrees best with the depth plane is kept.

The centre ray is the intersection of the quad's diagonals in undistorted coordinates (the
projection of the square's centre, by projective invariance). Depth along that ray is the
inverse-variance mean of the two estimates: the depth one has variance (residual scale)²/n plus
a floor; the PnP one grows as z·σ_px/L for a marker L pixels wide.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.cameras.camera import Intrinsics
from pipeline.config.keys import default
from pipeline.errors import ConfigError
from pipeline.extract.detect import Detections

__all__ = [
    "Marker3DConfig",
    "MarkerObservation",
    "PlaneFit",
    "fit_marker_plane",
    "observe_markers",
    "centre_ray",
]

_MAD_TO_SIGMA = 1.4826
_EYE = np.eye(3)


@dataclass(frozen=True)
class Marker3DConfig:
    """How a detection becomes a 3-D point.

    Attributes:
        shrink: The quad is scaled by this factor about its centre before depth is sampled.
        min_depth_pixels: Fewer valid depth pixels than this and the depth estimate is skipped.
        mad_k: Depth pixels further than ``mad_k`` robust sigmas from the median are rejected.
        corner_sigma_px: Corner noise assumed for the PnP variance [px].
        depth_floor_m: Systematic depth uncertainty added to the depth estimate's sigma [m].
        min_depth_m: Depth values below this are invalid [m].
        max_depth_m: Depth values above this are invalid [m].
    """

    shrink: float = default("extract.markers", "shrink")
    min_depth_pixels: int = default("extract.markers", "min_depth_pixels")
    mad_k: float = default("extract.markers", "mad_k")
    corner_sigma_px: float = default("extract.markers", "corner_sigma_px")
    depth_floor_m: float = default("extract.markers", "depth_floor_m")
    min_depth_m: float = default("extract.markers", "min_depth_m")
    max_depth_m: float = default("extract.markers", "max_depth_m")

    def __post_init__(self) -> None:
        if not 0 < self.shrink <= 1:
            raise ConfigError(f"extract.markers.shrink must be in (0, 1], got {self.shrink}")
        if self.min_depth_pixels < 3 or not self.mad_k > 0 or not self.corner_sigma_px > 0:
            raise ConfigError(
                "extract.markers: min_depth_pixels >= 3, mad_k > 0 and corner_sigma_px > 0 are required"
            )
        if not (self.depth_floor_m >= 0 and 0 < self.min_depth_m < self.max_depth_m):
            raise ConfigError(
                "extract.markers: need depth_floor_m >= 0 and 0 < min_depth_m < max_depth_m"
            )


@dataclass(frozen=True)
class PlaneFit:
    """A plane 1/z = a·x + b·y + c fitted to a marker's depth pixels.

    Attributes:
        coef: (a, b, c) [1/m], shape (3,); the plane's normal is parallel to it.
        sigma: Robust scale of the depth residuals [m].
        n: Number of inlier pixels.
    """

    coef: np.ndarray
    sigma: float
    n: int

    def depth_on(self, rays: np.ndarray) -> np.ndarray:
        """Depth z [m] where normalised rays (x, y) meet the plane, shape (N,) from (N, 2)."""
        return 1.0 / (rays @ self.coef[:2] + self.coef[2])

    @property
    def normal(self) -> np.ndarray:
        """Unit normal facing the camera (negative z), shape (3,)."""
        n = self.coef / np.linalg.norm(self.coef)
        return -n if n[2] > 0 else n


@dataclass(frozen=True)
class MarkerObservation:
    """One marker seen in one frame, in the camera frame.

    Attributes:
        id: ArUco id.
        center: Fused centre [m], camera frame, shape (3,).
        normal: Unit normal out of the printed face, camera frame, shape (3,).
        z_depth: Depth of the centre from the depth map [m] (NaN when too few valid pixels).
        z_pnp: Depth of the centre from PnP [m].
        sigma_z: Standard deviation of the fused depth [m].
        depth_pixels: Valid depth pixels used.
        cos_view: Cosine of the angle between the normal and the line of sight, in (0, 1].
    """

    id: int
    center: np.ndarray
    normal: np.ndarray
    z_depth: float
    z_pnp: float
    sigma_z: float
    depth_pixels: int
    cos_view: float


def centre_ray(rays: np.ndarray) -> np.ndarray:
    """Intersection of the diagonals of an undistorted quad, shape (2,) from corners (4, 2)."""
    p0, p1, p2, p3 = rays
    d1, d2 = p2 - p0, p3 - p1
    a = np.array([[d1[0], -d2[0]], [d1[1], -d2[1]]])
    try:
        t = np.linalg.solve(a, p1 - p0)[0]
    except np.linalg.LinAlgError:
        return rays.mean(axis=0)
    return p0 + t * d1


def fit_marker_plane(
    depth_m: np.ndarray, quad_px: np.ndarray, lens: Intrinsics, config: Marker3DConfig
) -> PlaneFit | None:
    """Robust plane through the valid depth inside a (shrunk) quad.

    Args:
        depth_m: Depth aligned to colour [m], shape (H, W); 0 where invalid.
        quad_px: Corner pixels [px], shape (4, 2).
        lens: The colour camera's lens.
        config: Sampling and rejection settings.

    Returns:
        The fit, or None when fewer than ``config.min_depth_pixels`` valid pixels remain.
    """
    centre = quad_px.mean(axis=0)
    quad = centre + config.shrink * (quad_px - centre)
    h, w = depth_m.shape
    x0, y0 = np.floor(quad.min(axis=0)).astype(int)
    x1, y1 = np.ceil(quad.max(axis=0)).astype(int) + 1
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    if x1 - x0 < 2 or y1 - y0 < 2:
        return None
    mask = np.zeros((y1 - y0, x1 - x0), dtype=np.uint8)
    cv2.fillConvexPoly(
        mask, np.round((quad - [x0, y0]) * 16).astype(np.int32), 1, lineType=cv2.LINE_8, shift=4
    )
    z = depth_m[y0:y1, x0:x1]
    ok = (mask > 0) & (z > config.min_depth_m) & (z < config.max_depth_m)
    vv, uu = np.nonzero(ok)
    if vv.size < config.min_depth_pixels:
        return None
    zs = z[vv, uu].astype(np.float64)
    med = np.median(zs)
    scale = max(_MAD_TO_SIGMA * np.median(np.abs(zs - med)), 1e-6)
    keep = np.abs(zs - med) <= config.mad_k * scale
    if keep.sum() < config.min_depth_pixels:
        return None
    pix = np.stack([uu[keep] + x0, vv[keep] + y0], axis=1).astype(np.float64)
    rays = lens.pixel_rays(pix)  # (n, 2)
    a = np.column_stack([rays, np.ones(len(rays))])  # (n, 3)
    try:
        coef = np.linalg.solve(a.T @ a, a.T @ (1.0 / zs[keep]))  # normal equations, 3 unknowns
    except np.linalg.LinAlgError:
        return None
    resid = zs[keep] - 1.0 / (a @ coef)
    return PlaneFit(coef=coef, sigma=float(np.std(resid)), n=int(keep.sum()))


def _pnp(rays: np.ndarray, size: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """IPPE-square poses (R, t) of a marker from its undistorted corner rays (4, 2); both solutions."""
    h = 0.5 * size
    obj = np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])
    n, rvecs, tvecs, _ = cv2.solvePnPGeneric(
        obj, rays.reshape(4, 1, 2), _EYE, None, flags=cv2.SOLVEPNP_IPPE_SQUARE
    )
    return [
        (cv2.Rodrigues(rvecs[i])[0], np.asarray(tvecs[i], dtype=float).reshape(3)) for i in range(n)
    ]


def observe_markers(
    detections: Detections,
    depth_m: np.ndarray,
    lens: Intrinsics,
    sizes: dict[int, float],
    config: Marker3DConfig,
) -> list[MarkerObservation]:
    """3-D observations of every detected marker whose size is known.

    Args:
        detections: Markers found in the colour frame.
        depth_m: Depth aligned to colour [m], shape (H, W); 0 where invalid.
        lens: The colour camera's lens.
        sizes: Side of the black square [m] by marker id; other ids are ignored.
        config: Depth sampling and fusion settings.

    Returns:
        One observation per usable detection, in id order.
    """
    out: list[MarkerObservation] = []
    for mid, quad in zip(detections.ids.tolist(), detections.corners, strict=True):
        if mid not in sizes:
            continue
        rays = lens.pixel_rays(quad)  # (4, 2)
        c = centre_ray(rays)
        m = np.array([c[0], c[1], 1.0])
        poses = _pnp(rays, sizes[mid])
        if not poses:
            continue
        plane = fit_marker_plane(depth_m, quad, lens, config)
        ref_normal = plane.normal if plane is not None else -m / np.linalg.norm(m)
        r, t = max(poses, key=lambda p: float(p[0][:, 2] @ ref_normal))
        normal = r[:, 2]
        z_pnp = float(t @ m / (m @ m))
        side_px = float(np.mean(np.linalg.norm(quad - np.roll(quad, -1, axis=0), axis=1)))
        var_pnp = (z_pnp * config.corner_sigma_px / side_px) ** 2
        if plane is not None:
            z_depth = float(plane.depth_on(c[None, :])[0])
            var_depth = plane.sigma**2 / plane.n + config.depth_floor_m**2
            w_d, w_p = 1.0 / var_depth, 1.0 / var_pnp
            z = (w_d * z_depth + w_p * z_pnp) / (w_d + w_p)
            sigma_z = (w_d + w_p) ** -0.5
            n_pix = plane.n
        else:
            z_depth, z, sigma_z, n_pix = float("nan"), z_pnp, var_pnp**0.5, 0
        cos_view = float(abs(normal @ m) / np.linalg.norm(m))
        out.append(
            MarkerObservation(
                id=int(mid),
                center=z * m,
                normal=normal,
                z_depth=z_depth,
                z_pnp=z_pnp,
                sigma_z=float(sigma_z),
                depth_pixels=n_pix,
                cos_view=max(cos_view, 1e-3),
            )
        )
    return out
