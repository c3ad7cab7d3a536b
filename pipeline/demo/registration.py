"""Where each camera stands in the cube frame, from the reference markers it sees.

The cube's reference markers are facts of the rig's build (their printed poses are listed in
``[cameras.reference_markers]``), so a camera's pose follows from one colour image: detect the
ArUco markers (:func:`pipeline.rig.scene.aruco_detector`), undistort the corners of the
reference ones to ideal normalised rays, and solve the perspective-n-point problem on all of
them at once (SQPnP, Terzakis & Lourakis, ECCV 2020, then Levenberg–Marquardt on the
reprojection error). The demo needs the cameras' poses to put what depth shows into the cube
frame; it never reads the simulator's camera poses.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.errors import CameraError
from pipeline.rig.camera import RGBDFrame
from pipeline.rig.scene import aruco_detector
from pipeline.rig.state import MarkerPose

__all__ = ["CameraExtrinsics", "register_camera"]


@dataclass(frozen=True, eq=False)
class CameraExtrinsics:
    """A camera's pose: x_camera = rotation @ x_cube + translation.

    Attributes:
        rotation: Cube → camera rotation, shape (3, 3).
        translation: Cube origin in the camera frame [m], shape (3,).
        markers: Reference marker ids used.
        reprojection_px: RMS reprojection error of their corners [px].
    """

    rotation: np.ndarray
    translation: np.ndarray
    markers: tuple[int, ...]
    reprojection_px: float

    @property
    def position(self) -> np.ndarray:
        """The camera's optical centre in the cube frame [m], shape (3,)."""
        return -self.rotation.T @ self.translation

    def to_cube(self, points: np.ndarray) -> np.ndarray:
        """Camera-frame points [m], shape (N, 3) → cube frame, shape (N, 3)."""
        return (np.asarray(points) - self.translation) @ self.rotation


def register_camera(
    frame: RGBDFrame,
    reference: Sequence[MarkerPose],
    dictionary: str = "DICT_4X4_50",
    min_markers: int = 2,
) -> CameraExtrinsics:
    """Estimate the pose of the camera that took ``frame`` from the reference markers in it.

    Args:
        frame: A colour (and depth) frame.
        reference: The cube's reference markers (their build poses, cube frame).
        dictionary: ArUco dictionary name.
        min_markers: Fewest reference markers that must be seen.

    Raises:
        CameraError: Fewer than ``min_markers`` reference markers were detected.
    """
    gray = cv2.cvtColor(frame.color, cv2.COLOR_RGB2GRAY)
    corners, ids, _ = aruco_detector(dictionary).detectMarkers(gray)
    known = {m.id: m for m in reference}
    seen = (
        []
        if ids is None
        else [
            (int(i), c.reshape(4, 2))
            for i, c in zip(ids.ravel(), corners, strict=True)
            if int(i) in known
        ]
    )
    if len(seen) < min_markers:
        raise CameraError(
            f"camera {frame.serial} sees {len(seen)} reference marker(s) {[i for i, _ in seen]}, "
            f"needs {min_markers} to find its pose; check the lighting and [cameras.reference_markers]"
        )
    seen.sort(key=lambda x: x[0])
    while True:
        rotation, translation, per_marker = _solve(frame, known, seen)
        worst = int(np.argmax(per_marker))
        # a partly hidden marker (behind the finger) has shifted corners: drop it and solve again
        if len(seen) <= max(min_markers, 3) or per_marker[worst] <= max(
            1.0, 3.0 * np.median(per_marker)
        ):
            break
        seen.pop(worst)
    rms = float(np.sqrt(np.mean(per_marker**2)))
    return CameraExtrinsics(rotation, translation, tuple(i for i, _ in seen), rms)


def _solve(
    frame: RGBDFrame, known: dict[int, MarkerPose], seen: list[tuple[int, np.ndarray]]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """PnP on the corners of ``seen``: rotation, translation and each marker's RMS reprojection [px]."""
    world = np.concatenate([known[i].corners() for i, _ in seen])  # (4K, 3)
    observed = np.concatenate([c for _, c in seen]).astype(float)  # (4K, 2)
    rays = frame.intrinsics.pixel_rays(observed)
    eye, zero = np.eye(3), np.zeros(5)
    ok, rvec, tvec = cv2.solvePnP(world, rays, eye, zero, flags=cv2.SOLVEPNP_SQPNP)
    if not ok:
        raise CameraError(f"camera {frame.serial}: the reference markers gave no pose (PnP failed)")
    rvec, tvec = cv2.solvePnPRefineLM(world, rays, eye, zero, rvec, tvec)
    rotation = cv2.Rodrigues(rvec)[0]
    pixels = frame.intrinsics.project(world @ rotation.T + tvec.ravel())
    err = np.sum((pixels - observed) ** 2, axis=1).reshape(-1, 4)
    return rotation, tvec.ravel(), np.sqrt(err.mean(axis=1))
