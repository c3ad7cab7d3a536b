"""Synthetic RGB-D frames with known answers, for the extraction tests.

Markers are real DICT_4X4_50 bitmaps (with a one-module white border) warped onto planes at
known poses in front of a grey background plane; depth is the analytic ray-plane depth. Images
are rendered at 4x resolution and area-averaged down (anti-aliasing); with distortion, every
output pixel samples the ideal image at its undistorted position.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.cameras.camera import Intrinsics

SS = 4  # supersampling factor


@dataclass(frozen=True)
class PlaneMarker:
    """A marker square in the camera frame: id, centre [m], rotation (columns x, y, normal), side [m]."""

    id: int
    center: np.ndarray
    rotation: np.ndarray
    size: float

    def corners(self) -> np.ndarray:
        """Black-square corners in ArUco order, camera frame [m], shape (4, 3)."""
        h = 0.5 * self.size
        local = np.array([[-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]])
        return self.center + local @ self.rotation.T


def rot(axis: str, deg: float) -> np.ndarray:
    """Rotation matrix about a principal axis by ``deg`` degrees."""
    a = np.deg2rad(deg)
    c, s = np.cos(a), np.sin(a)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def facing(tilt_x: float = 0.0, tilt_y: float = 0.0) -> np.ndarray:
    """Marker rotation facing the camera (normal -z, bitmap up = image up), then tilted."""
    base = np.array(
        [[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]]
    )  # x right, y up (image -v), normal to camera
    return rot("x", tilt_x) @ rot("y", tilt_y) @ base


def default_lens(dist: tuple[float, ...] = ()) -> Intrinsics:
    """A 640x480 RealSense-like colour camera, Brown-Conrady distorted when ``dist`` is given."""
    coeffs = tuple(dist) if dist else (0.0,) * 5
    return Intrinsics(
        640, 480, 615.0, 615.0, 319.5, 239.5, "brown_conrady" if dist else "none", coeffs
    )


def render(
    lens: Intrinsics,
    markers: list[PlaneMarker],
    background_z: float = 0.8,
    noise_m: float = 0.0,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray]:
    """Colour (H, W, 3) uint8 and depth [m] (H, W) float64 of markers in front of a wall."""
    w, h = lens.width, lens.height
    big_k = lens.camera_matrix()
    big_k[0, 0] *= SS
    big_k[1, 1] *= SS
    big_k[0, 2] = (big_k[0, 2] + 0.5) * SS - 0.5
    big_k[1, 2] = (big_k[1, 2] + 0.5) * SS - 0.5
    ideal = np.full((h * SS, w * SS), 150, dtype=np.uint8)
    dictionary = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    cells, px = 6, 40  # 4x4 bits + black border; pixels per cell in the bitmap
    for mk in sorted(markers, key=lambda m: -m.center[2]):
        bmp = cv2.aruco.generateImageMarker(dictionary, mk.id, cells * px)
        bmp = cv2.copyMakeBorder(bmp, px, px, px, px, cv2.BORDER_CONSTANT, value=255)
        src = (
            np.array(
                [
                    [px, px],
                    [px + cells * px, px],
                    [px + cells * px, px + cells * px],
                    [px, px + cells * px],
                ],
                dtype=np.float32,
            )
            - 0.5
        )
        c3 = mk.corners()
        dst = (c3 @ big_k.T)[:, :2] / c3[:, 2:]
        hmat = cv2.getPerspectiveTransform(src, dst.astype(np.float32))
        warped = cv2.warpPerspective(
            bmp, hmat, ideal.shape[::-1], flags=cv2.INTER_LINEAR, borderValue=0
        )
        inside = cv2.warpPerspective(
            np.ones_like(bmp), hmat, ideal.shape[::-1], flags=cv2.INTER_NEAREST, borderValue=0
        )
        ideal[inside > 0] = warped[inside > 0]
    # sample the ideal image at each output pixel's (sub-sampled) undistorted position
    if lens.distorted:
        # the undistortion map is smooth: compute it on a coarse grid, interpolate it to 4x
        step = 4.0
        cu, cv = np.arange(-1.0, w + step, step), np.arange(-1.0, h + step, step)
        gu, gv = np.meshgrid(cu, cv)
        rays = lens.pixel_rays(np.stack([gu.ravel(), gv.ravel()], axis=1))
        fine_u = (np.arange(w * SS) + 0.5) / SS - 0.5
        fine_v = (np.arange(h * SS) + 0.5) / SS - 0.5
        maps = []
        for c, k in ((0, 0), (1, 1)):
            coarse = (rays[:, c] * big_k[k, k] + big_k[k, 2]).reshape(gu.shape).astype(np.float32)
            fx = ((fine_u - cu[0]) / step).astype(np.float32)
            fy = ((fine_v - cv[0]) / step).astype(np.float32)
            mx, my = np.meshgrid(fx, fy)
            maps.append(cv2.remap(coarse, mx, my, cv2.INTER_CUBIC))
        ideal = cv2.remap(ideal, maps[0], maps[1], cv2.INTER_LINEAR, borderValue=150)
    grey = cv2.resize(ideal, (w, h), interpolation=cv2.INTER_AREA)
    color = np.repeat(grey[:, :, None], 3, axis=2)
    # depth: nearest plane hit by each pixel's ray
    pu, pv = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    rays = lens.pixel_rays(np.stack([pu.ravel(), pv.ravel()], axis=1))
    m = np.column_stack([rays, np.ones(len(rays))])  # (HW, 3)
    depth = np.full(len(m), background_z)
    for mk in markers:
        n = mk.rotation[:, 2]
        z = (n @ mk.center) / (m @ n)
        hit = m * z[:, None] - mk.center
        lx, ly = hit @ mk.rotation[:, 0], hit @ mk.rotation[:, 1]
        half = 0.5 * mk.size * 8 / 6  # black square plus the white border
        on = (np.abs(lx) <= half) & (np.abs(ly) <= half) & (z > 0) & (z < depth)
        depth[on] = z[on]
    depth = depth.reshape(h, w)
    if noise_m > 0:
        depth = (
            depth + np.random.default_rng(seed).normal(0, noise_m, depth.shape) * (depth / 0.5) ** 2
        )
    return color, depth


def wall_scene() -> tuple[list, np.ndarray, np.ndarray]:
    """Reference markers on a cube wall (MarkerPose list) and a camera pose looking at them.

    Returns:
        (references, cube-from-camera rotation (3, 3), camera position in the cube [m] (3,)).
    """
    from pipeline.cameras.marker import MarkerPose

    refs = []
    for k, (x, z) in enumerate(
        [(-0.12, 0.06), (0.12, 0.06), (-0.12, 0.2), (0.12, 0.2), (0.0, 0.24)]
    ):
        refs.append(
            MarkerPose(
                id=20 + k,
                center=np.array([x, 0.2, z]),
                normal=np.array([0, -1.0, 0]),
                x_axis=np.array([-1.0, 0, 0]),
                size=0.03,
            )
        )
    # camera at y = -0.25 looking along +y (image x = cube +x, image y = cube -z), turned a little
    look = rot("z", 8) @ rot("x", -5)
    r_cube_cam = look @ np.column_stack([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    return refs, r_cube_cam, np.array([0.02, -0.25, 0.14])


def to_camera(markers: list, r_cube_cam: np.ndarray, position: np.ndarray) -> list[PlaneMarker]:
    """Cube-frame MarkerPoses as camera-frame PlaneMarkers."""
    r_cam = r_cube_cam.T
    out = []
    for m in markers:
        rot_m = r_cam @ np.column_stack([m.x_axis, m.y_axis, m.normal])
        out.append(PlaneMarker(m.id, r_cam @ (m.center - position), rot_m, m.size))
    return out


def finger_markers(alpha: float) -> list:
    """Three 8 mm markers facing the camera (-y), swinging with ``alpha`` [steps]."""
    from pipeline.cameras.marker import MarkerPose

    out = []
    for i in range(3):
        a = np.deg2rad(0.05 * alpha) * (i + 1) / 3
        c = np.array([0.0 + 0.015 * np.sin(a) * (i + 1), 0.0, 0.22 - 0.04 * (i + 1) * np.cos(a)])
        n = np.array([np.sin(0.5 * a), -np.cos(0.5 * a), 0.0])
        out.append(
            MarkerPose(id=i, center=c, normal=n, x_axis=np.cross([0, 0, 1.0], n) * -1, size=0.008)
        )
    return out
