"""Each camera's pose in the cube frame, from the reference markers on the cube's walls.

The reference markers are fixed, so their detections are pooled over the first frames of a
recording: per marker, the median of its corner pixels and of its depth-deprojected corners
(the corner rays meet the marker's robust depth plane, see :mod:`markers3d`). Then

1. ``solvePnP`` (SQPnP, then Levenberg-Marquardt) on all reference corners gives the pose from
   the image alone (Terzakis & Lourakis, "A consistently fast and globally optimal solution to
   the perspective-n-point problem", ECCV 2020);
2. a rigid Kabsch fit of the depth-deprojected corners to their cube-frame positions gives it
   from depth alone (Kabsch, Acta Cryst. A32, 1976);
3. both residuals are minimised jointly from the Kabsch pose (reprojection error over the corner
   noise, 3-D error over the depth noise), so the image fixes the rotation and the lateral
   position and depth fixes the distance.

The result carries its residuals and warnings: too few reference markers seen, or residuals
above the configured limits.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.optimize import least_squares

from pipeline.cameras.camera import Intrinsics
from pipeline.cameras.marker import MarkerPose
from pipeline.config.keys import default
from pipeline.errors import ConfigError, ExtractError
from pipeline.extract.detect import Detections
from pipeline.extract.markers3d import Marker3DConfig, fit_marker_plane

_EYE = np.eye(3)

__all__ = [
    "RegistrationConfig",
    "CameraRegistration",
    "ReferenceViews",
    "register_camera",
    "kabsch",
]


@dataclass(frozen=True)
class RegistrationConfig:
    """Limits for camera registration.

    Attributes:
        min_markers: Fewer reference markers than this in a camera is an error; one more than
            that is still a warning below ``warn_markers``.
        warn_markers: Fewer reference markers than this gives a warning.
        max_reprojection_px: Reprojection RMS above this gives a warning [px].
        max_depth_residual_m: 3-D RMS of deprojected corners above this gives a warning [m].
        corner_sigma_px: Corner noise used to weight reprojection residuals [px].
        depth_sigma_m: Depth noise used to weight 3-D residuals [m].
    """

    min_markers: int = default("extract.registration", "min_markers")
    warn_markers: int = default("extract.registration", "warn_markers")
    max_reprojection_px: float = default("extract.registration", "max_reprojection_px")
    max_depth_residual_m: float = default("extract.registration", "max_depth_residual_m")
    corner_sigma_px: float = default("extract.registration", "corner_sigma_px")
    depth_sigma_m: float = default("extract.registration", "depth_sigma_m")

    def __post_init__(self) -> None:
        if self.min_markers < 1 or self.warn_markers < self.min_markers:
            raise ConfigError("extract.registration: need 1 <= min_markers <= warn_markers")
        if (
            min(
                self.max_reprojection_px,
                self.max_depth_residual_m,
                self.corner_sigma_px,
                self.depth_sigma_m,
            )
            <= 0
        ):
            raise ConfigError("extract.registration: limits and sigmas must be positive")


@dataclass(frozen=True)
class CameraRegistration:
    """A camera's estimated pose in the cube frame.

    Attributes:
        camera: Camera name (``cam0``, ...).
        rotation: Cube-from-camera rotation, shape (3, 3): columns are the camera axes in the cube.
        position: Camera centre in the cube frame [m], shape (3,).
        marker_ids: Reference markers used.
        reprojection_rms_px: RMS reprojection error of the reference corners [px].
        depth_rms_m: RMS distance of depth-deprojected corners from their known positions [m].
        frames: Frames pooled.
        warnings: Human-readable warnings (empty when all is well).
    """

    camera: str
    rotation: np.ndarray
    position: np.ndarray
    marker_ids: tuple[int, ...]
    reprojection_rms_px: float
    depth_rms_m: float
    frames: int
    warnings: tuple[str, ...] = field(default=())

    def to_cube(self, points: np.ndarray) -> np.ndarray:
        """Camera-frame points [m], shape (N, 3), in the cube frame."""
        return points @ self.rotation.T + self.position

    def vectors_to_cube(self, vectors: np.ndarray) -> np.ndarray:
        """Camera-frame directions, shape (N, 3), in the cube frame."""
        return vectors @ self.rotation.T

    def to_json(self) -> dict[str, object]:
        """A JSON-ready description (for table metadata)."""
        return {
            "camera": self.camera,
            "rotation": np.round(self.rotation, 12).tolist(),
            "position_m": np.round(self.position, 12).tolist(),
            "marker_ids": list(self.marker_ids),
            "reprojection_rms_px": round(self.reprojection_rms_px, 6),
            "depth_rms_m": round(self.depth_rms_m, 9),
            "frames": self.frames,
            "warnings": list(self.warnings),
        }


class ReferenceViews:
    """Reference-marker observations of one camera, pooled over frames (build, then register)."""

    def __init__(
        self,
        camera: str,
        lens: Intrinsics,
        references: Sequence[MarkerPose],
        config: Marker3DConfig,
    ) -> None:
        self.camera, self.lens, self.config = camera, lens, config
        self.references = {m.id: m for m in references}
        self._pixels: dict[int, list[np.ndarray]] = {}
        self._points: dict[int, list[np.ndarray]] = {}
        self.frames = 0

    def add(self, detections: Detections, depth_m: np.ndarray) -> None:
        """Pool one frame's reference-marker detections and depth [m], shape (H, W)."""
        self.frames += 1
        for mid, quad in zip(detections.ids.tolist(), detections.corners, strict=True):
            if mid not in self.references:
                continue
            self._pixels.setdefault(mid, []).append(quad)
            plane = fit_marker_plane(depth_m, quad, self.lens, self.config)
            if plane is not None:
                rays = self.lens.pixel_rays(quad)
                z = plane.depth_on(rays)
                self._points.setdefault(mid, []).append(
                    np.column_stack([rays, np.ones(4)]) * z[:, None]
                )

    def pooled(self) -> tuple[list[int], np.ndarray, np.ndarray, np.ndarray]:
        """Ids, cube corners (4M, 3), median pixels (4M, 2), median deprojected corners (4M, 3) (NaN if no depth)."""
        ids = sorted(self._pixels)
        cube = (
            np.concatenate([self.references[i].corners() for i in ids]) if ids else np.zeros((0, 3))
        )
        pix = (
            np.concatenate([np.median(self._pixels[i], axis=0) for i in ids])
            if ids
            else np.zeros((0, 2))
        )
        pts = [
            np.median(self._points[i], axis=0) if i in self._points else np.full((4, 3), np.nan)
            for i in ids
        ]
        return ids, cube, pix, (np.concatenate(pts) if pts else np.zeros((0, 3)))


def kabsch(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rigid (R, t) minimising ‖R·src + t − dst‖², for points of shape (N, 3), N >= 3."""
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    u, _, vt = np.linalg.svd((src - cs).T @ (dst - cd))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return r, cd - r @ cs


def _solve(
    cube: np.ndarray,
    pix: np.ndarray,
    cam_pts: np.ndarray,
    lens: Intrinsics,
    config: RegistrationConfig,
) -> tuple[np.ndarray, np.ndarray] | None:
    """Camera-from-cube (R, t) from reference corners: PnP, Kabsch on depth, then both jointly."""
    rays = lens.pixel_rays(pix).reshape(
        -1, 1, 2
    )  # undistorted: PnP with K = I works for any lens model
    ok, rvec, tvec = cv2.solvePnP(cube, rays, _EYE, None, flags=cv2.SOLVEPNP_SQPNP)
    if not ok:
        return None
    rvec, tvec = cv2.solvePnPRefineLM(cube, rays, _EYE, None, rvec, tvec)
    has_depth = np.all(np.isfinite(cam_pts), axis=1)
    if has_depth.sum() >= 4:
        r0, t0 = kabsch(cube[has_depth], cam_pts[has_depth])
        x0 = np.concatenate([cv2.Rodrigues(r0)[0].ravel(), t0])
    else:
        x0 = np.concatenate([rvec.ravel(), tvec.ravel()])

    def residuals(x: np.ndarray) -> np.ndarray:
        r = cv2.Rodrigues(x[:3])[0]
        r_img = (lens.project(cube @ r.T + x[3:]) - pix).ravel() / config.corner_sigma_px
        r_3d = ((cube[has_depth] @ r.T + x[3:]) - cam_pts[has_depth]).ravel() / config.depth_sigma_m
        return np.concatenate([r_img, r_3d])

    sol = least_squares(residuals, x0, method="lm", xtol=1e-12, ftol=1e-12)
    return cv2.Rodrigues(sol.x[:3])[0], sol.x[3:]


def register_camera(views: ReferenceViews, config: RegistrationConfig) -> CameraRegistration:
    """Estimate one camera's pose from its pooled reference-marker views.

    While the reprojection RMS exceeds ``max_reprojection_px`` and more than ``warn_markers``
    markers remain, the marker whose removal at least halves the RMS of the others (partly
    hidden, seen at a grazing angle, or not where the cube's description puts it) is left out.

    Raises:
        ExtractError: The camera saw fewer than ``config.min_markers`` reference markers.
    """
    ids, cube, pix, cam_pts = views.pooled()
    lens = views.lens
    if len(ids) < config.min_markers:
        raise ExtractError(
            f"camera {views.camera} saw {len(ids)} reference markers in {views.frames} frames "
            f"(needs >= {config.min_markers}, known ids {sorted(views.references)}); aim the camera at the cube walls"
        )
    warnings: list[str] = []
    keep = np.ones(len(ids), dtype=bool)

    def fit(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        rows = np.repeat(mask, 4)
        pose = _solve(cube[rows], pix[rows], cam_pts[rows], lens, config)
        if pose is None:
            raise ExtractError(
                f"camera {views.camera}: solvePnP failed on {int(mask.sum())} reference markers"
            )
        err = np.linalg.norm(lens.project(cube[rows] @ pose[0].T + pose[1]) - pix[rows], axis=1)
        return pose[0], pose[1], float(np.sqrt(np.mean(err**2)))

    r_cam, t_cam, rms = fit(keep)
    while rms > config.max_reprojection_px and keep.sum() > config.warn_markers:
        # leave one out: the marker whose removal leaves the others most consistent
        trials = []
        for k in np.flatnonzero(keep):
            mask = keep.copy()
            mask[k] = False
            trials.append((fit(mask), k))
        (r2, t2, rms2), k = min(trials, key=lambda tr: tr[0][2])
        if rms2 > 0.5 * rms:
            break
        keep[k] = False
        warnings.append(
            f"camera {views.camera}: reference marker {ids[k]} disagrees with the others (reprojection RMS {rms:.2f} px with it, {rms2:.2f} px without); left out"
        )
        r_cam, t_cam, rms = r2, t2, rms2
    used = [i for i, k in zip(ids, keep, strict=True) if k]
    rows = np.repeat(keep, 4)
    proj = lens.project(cube[rows] @ r_cam.T + t_cam)
    rms_px = float(np.sqrt(np.mean(np.sum((proj - pix[rows]) ** 2, axis=1))))
    has_depth = rows & np.all(np.isfinite(cam_pts), axis=1)
    d3 = (cube[has_depth] @ r_cam.T + t_cam) - cam_pts[has_depth]
    rms_3d = float(np.sqrt(np.mean(np.sum(d3**2, axis=1)))) if has_depth.any() else float("nan")
    if len(used) < config.warn_markers:
        warnings.append(
            f"camera {views.camera} sees only {len(used)} usable reference markers (ids {used}); {config.warn_markers} or more give a reliable pose"
        )
    if rms_px > config.max_reprojection_px:
        warnings.append(
            f"camera {views.camera} reprojection RMS {rms_px:.2f} px exceeds {config.max_reprojection_px} px"
        )
    if not rms_3d <= config.max_depth_residual_m:
        warnings.append(
            f"camera {views.camera} depth residual RMS {rms_3d * 1e3:.2f} mm exceeds {config.max_depth_residual_m * 1e3:.2f} mm"
        )
    return CameraRegistration(
        camera=views.camera,
        rotation=r_cam.T,
        position=-r_cam.T @ t_cam,
        marker_ids=tuple(used),
        reprojection_rms_px=rms_px,
        depth_rms_m=rms_3d,
        frames=views.frames,
        warnings=tuple(warnings),
    )
