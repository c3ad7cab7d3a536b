"""A virtual RGB-D camera: a pinhole (optionally Brown-Conrady distorted) view of a :class:`Scene`.

It behaves like a RealSense D405/D415 delivering colour with depth aligned to it: depth is the
z coordinate in the colour camera's optical frame (x right, y down, z forward), in units of
``depth_scale`` metres, and 0 where nothing was measured. The static background (walls,
floor, ceiling, reference markers) is rendered once per camera and cached; each frame
rasterises only the finger's triangles and ray-casts its markers inside their bounding boxes,
then applies :class:`~pipeline.rig.noise.NoiseModel`.

Noise for frame n of camera i with seed s is drawn from ``default_rng((s, i, n))``, so a frame
depends only on the scene, the seed and its number: a resumed recording that calls
:meth:`VirtualCamera.seek` gets the same frames as an uninterrupted one.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field

import cv2
import numpy as np

from pipeline.cameras.camera import Intrinsics, RGBDFrame
from pipeline.cameras.marker import MarkerPose
from pipeline.rig._raster import box_inside, rasterise_triangles, raycast_square
from pipeline.rig.camera_pose import CameraPose
from pipeline.rig.noise import NoiseModel
from pipeline.rig.scene import Scene, TubeMesh, border_ratio, marker_mipmaps
from pipeline.rig.state import FingerState

__all__ = ["CameraPose", "VirtualCameraConfig", "VirtualCamera"]

_MARKER_DEPTH_TOLERANCE = 3e-4  # a marker wins over the finger surface up to this far behind it [m]


@dataclass(frozen=True)
class VirtualCameraConfig:
    """One virtual camera.

    Attributes:
        serial: Device serial to report.
        intrinsics: Colour intrinsics (and image size).
        pose: Pose in the cube frame.
        depth_scale: Metres per depth unit.
        fps: Frame rate [Hz] of the default clock (timestamp = frame number / fps).
    """

    serial: str
    intrinsics: Intrinsics
    pose: CameraPose
    depth_scale: float = 1e-4
    fps: float = 30.0

    def __post_init__(self) -> None:
        if not self.depth_scale > 0:
            raise ValueError(f"depth_scale must be positive [m/unit], got {self.depth_scale}")
        if not self.fps > 0:
            raise ValueError(f"fps must be positive [Hz], got {self.fps}")


@dataclass
class _Background:
    color: np.ndarray  # (H, W, 3) uint8 [DN]
    depth: np.ndarray  # (H, W) float32 [m]
    cos: np.ndarray  # (H, W) float32


@dataclass
class VirtualCamera:
    """A rendered camera in a :class:`Scene`; implements :class:`~pipeline.cameras.camera.Camera`.

    Attributes:
        config: Pose, intrinsics, serial.
        scene: The scene it looks at (shared with the other cameras).
        noise: Sensor noise model.
        seed: Noise seed.
        index: Camera index (enters the noise seed, so cameras differ).
        clock: Returns the timestamp [s] of the next frame; default frame number / fps.
    """

    config: VirtualCameraConfig
    scene: Scene
    noise: NoiseModel = field(default_factory=NoiseModel)
    seed: int = 0
    index: int = 0
    clock: Callable[[], float] | None = None
    _frame_number: int = field(default=0, init=False, repr=False)
    _rays: np.ndarray | None = field(default=None, init=False, repr=False)
    _background: _Background | None = field(default=None, init=False, repr=False)

    @property
    def serial(self) -> str:
        """Device serial."""
        return self.config.serial

    @property
    def intrinsics(self) -> Intrinsics:
        """Colour intrinsics."""
        return self.config.intrinsics

    @property
    def depth_scale(self) -> float:
        """Metres per depth unit."""
        return self.config.depth_scale

    @property
    def pose(self) -> CameraPose:
        """The true pose in the cube frame (ground truth: tests and evaluation only)."""
        return self.config.pose

    def set_finger_state(self, state: FingerState | None) -> None:
        """Show the finger in ``state`` in this camera's scene, and so in every camera sharing it."""
        self.scene.set_finger_state(state)

    def seek(self, frame_number: int) -> None:
        """Make the next :meth:`capture` frame number ``frame_number`` (resuming a recording)."""
        if frame_number < 0:
            raise ValueError(f"frame number must be >= 0, got {frame_number}")
        self._frame_number = int(frame_number)

    def close(self) -> None:
        """Nothing to release."""

    # ----------------------------------------------------------------------------- truth
    def project_truth(self, points: np.ndarray) -> np.ndarray:
        """Ground-truth pixels (u, v) of cube-frame points [m], shape (N, 3) -> (N, 2)."""
        return self.intrinsics.project(self.pose.to_camera(points))

    def visible_marker_ids(
        self, markers: Iterable[MarkerPose], max_angle_deg: float = 60.0, min_side_px: float = 12.0
    ) -> list[int]:
        """Ids of markers a detector should find in an exact frame (ground truth).

        A marker counts as visible when it faces the camera within ``max_angle_deg``, its
        projected side is at least ``min_side_px``, all its corners (with the white border) lie
        in the image, and the exact depth at points spread over it equals its plane (nothing
        in front of it).
        """
        depth = self.render_exact()[1]
        intr, ids = self.intrinsics, []
        for m in markers:
            c = self.pose.to_camera(m.center)
            n = m.normal @ self.pose.rotation
            if -(n @ c) / np.linalg.norm(c) < np.cos(np.radians(max_angle_deg)):
                continue
            outer = MarkerPose(
                m.id, m.center, m.normal, m.x_axis, m.size * border_ratio(self.scene.dictionary)
            )
            uv = self.project_truth(outer.corners())
            if not (
                np.all(uv >= 1)
                and np.all(uv[:, 0] <= intr.width - 2)
                and np.all(uv[:, 1] <= intr.height - 2)
            ):
                continue
            inner = self.project_truth(m.corners())
            if np.min(np.linalg.norm(inner - np.roll(inner, 1, axis=0), axis=1)) < min_side_px:
                continue
            ring = outer.corners()
            probe = m.center + 0.88 * (
                np.concatenate([ring, 0.5 * (ring + np.roll(ring, 1, axis=0))]) - m.center
            )
            pts = np.concatenate([probe, [m.center]])
            uvp = np.rint(self.project_truth(pts)).astype(int)
            z_true = self.pose.to_camera(pts)[:, 2]
            if np.all(np.abs(depth[uvp[:, 1], uvp[:, 0]] - z_true) < 1e-3):
                ids.append(m.id)
        return ids

    # ----------------------------------------------------------------------------- render
    def _ray_map(self) -> np.ndarray:
        if self._rays is None:
            intr = self.intrinsics
            u, v = np.meshgrid(
                np.arange(intr.width, dtype=float), np.arange(intr.height, dtype=float)
            )
            self._rays = intr.pixel_rays(np.stack([u, v], -1)).astype(np.float32)
        return self._rays

    def _draw_square(
        self,
        color: np.ndarray,
        depth: np.ndarray,
        cos: np.ndarray,
        marker: MarkerPose,
        shade_normal: np.ndarray,
        on_surface: bool,
    ) -> None:
        """Composite one marker (with its white border) into the frame, z-tested."""
        intr, pose, rays = self.intrinsics, self.pose, self._ray_map()
        ratio = border_ratio(self.scene.dictionary)
        c = pose.to_camera(marker.center)
        n = marker.normal @ pose.rotation
        xa = marker.x_axis @ pose.rotation
        hit = raycast_square(
            c,
            n,
            xa,
            marker.size * ratio,
            marker_mipmaps(self.scene.dictionary, marker.id),
            intr,
            rays,
        )
        if hit is None:
            return
        h, w = hit.coverage.shape
        win = np.s_[hit.v0 : hit.v0 + h, hit.u0 : hit.u0 + w]
        z_under = depth[win]
        tol = 1e-3 if on_surface else _MARKER_DEPTH_TOLERANCE
        front = (hit.coverage > 0) & ((z_under <= 0) | (hit.depth <= z_under + tol))
        if not front.any():
            return
        brightness = np.float32(255.0 * self.scene.appearance.shade(shade_normal))
        alpha = np.where(front, hit.coverage, np.float32(0.0))[..., None]
        blend = color[win] * (1.0 - alpha) + (hit.value * brightness)[..., None] * alpha
        color[win] = (blend + 0.5).astype(np.uint8)  # a convex blend of values in [0, 255]
        take = front & (hit.coverage >= 0.5)
        depth[win] = np.where(take, hit.depth, z_under)
        cos[win] = np.where(take, hit.cos, cos[win])

    def background(self) -> _Background:
        """The cached render of the empty cube with its reference markers."""
        if self._background is not None:
            return self._background
        intr, pose, scene = self.intrinsics, self.pose, self.scene
        if not scene.cube.contains(pose.position):
            raise ValueError(
                f"camera {self.serial} at {pose.position.tolist()} is outside the cube {scene.cube.size}"
            )
        rays = self._ray_map().reshape(-1, 2).astype(float)
        dirs = (
            np.column_stack([rays, np.ones(rays.shape[0])]) @ pose.rotation.T
        )  # (N, 3), z = ray parameter
        z, face = box_inside(pose.position, dirs, scene.cube.lower, scene.cube.upper)
        normals = np.zeros((6, 3))
        normals[[0, 1, 2, 3, 4, 5], [0, 0, 1, 1, 2, 2]] = [1, -1, 1, -1, 1, -1]  # inward
        albedo = np.asarray(scene.appearance.walls, dtype=float)
        bright = scene.appearance.shade(normals)
        color = (albedo * bright[:, None])[face]
        cos = np.abs(np.einsum("ij,ij->i", dirs, normals[face])) / np.linalg.norm(dirs, axis=1)
        shape = (intr.height, intr.width)
        bg = _Background(
            color=(color.reshape(*shape, 3) + 0.5).astype(np.uint8),
            depth=z.reshape(shape).astype(np.float32),
            cos=cos.reshape(shape).astype(np.float32),
        )
        for m in scene.reference_markers:
            self._draw_square(bg.color, bg.depth, bg.cos, m, m.normal, on_surface=True)
        for a in (bg.color, bg.depth, bg.cos):
            a.setflags(write=False)
        self._background = bg
        return bg

    def _draw_mesh(
        self,
        color: np.ndarray,
        depth: np.ndarray,
        cos: np.ndarray,
        mesh: TubeMesh,
        albedo: tuple[float, ...],
    ) -> None:
        """Z-buffer a matte mesh of one albedo into the frame."""
        pose, intr = self.pose, self.intrinsics
        verts = pose.to_camera(mesh.vertices)
        normals = mesh.normals @ pose.rotation
        # per-vertex brightness and |cos| of the view angle, interpolated over the triangles
        bright = self.scene.appearance.shade(mesh.normals)
        cos_v = np.abs(np.einsum("ij,ij->i", normals, verts)) / np.linalg.norm(verts, axis=1)
        flat_d, flat_c, flat_cos = depth.reshape(-1), color.reshape(-1, 3), cos.reshape(-1)
        frags = rasterise_triangles(
            verts,
            normals,
            mesh.triangles,
            intr,
            self._ray_map(),
            flat_d,
            np.column_stack([bright, cos_v]),
        )
        if frags.pixel.size:
            rgb = np.asarray(albedo, dtype=np.float32)
            flat_c[frags.pixel] = (rgb[None, :] * frags.values[:, :1] + 0.5).astype(np.uint8)
            flat_cos[frags.pixel] = frags.values[:, 1]

    def render_exact(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The noise-free frame: RGB uint8 (H, W, 3), depth z [m] and |cos incidence|, float32 (H, W)."""
        bg = self.background()
        color, depth, cos = bg.color.copy(), bg.depth.copy(), bg.cos.copy()
        mesh, state, ball = self.scene.finger_mesh, self.scene.finger_state, self.scene.ball
        if mesh is not None and state is not None:
            self._draw_mesh(color, depth, cos, mesh, self.scene.appearance.finger)
        if ball is not None and self.scene.ball_mesh is not None:
            self._draw_mesh(color, depth, cos, self.scene.ball_mesh, ball.color)
        if mesh is not None and state is not None:
            for m in state.markers:
                self._draw_square(color, depth, cos, m, m.normal, on_surface=False)
        return color, depth, cos

    def capture(self) -> RGBDFrame:
        """Render the next frame of the current scene, with noise."""
        n = self._frame_number
        color, depth, cos = self.render_exact()
        rng = np.random.default_rng((self.seed, self.index, n))
        rgb, depth = self.noise.apply(color, depth, cos, rng, bank_seed=self.seed)
        units = cv2.multiply(
            depth, 1.0 / self.depth_scale, dtype=cv2.CV_16U
        )  # rounds and saturates
        stamp = self.clock() if self.clock is not None else n / self.config.fps
        self._frame_number = n + 1
        return RGBDFrame(
            color=rgb,
            depth=units,
            depth_scale=self.depth_scale,
            intrinsics=self.intrinsics,
            serial=self.serial,
            frame_number=n,
            timestamp=float(stamp),
            timestamp_domain="simulation",
        )
