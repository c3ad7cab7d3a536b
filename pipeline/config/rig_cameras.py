"""The rig's cameras, ``[cameras*]``, parsed once into a :class:`CameraConfig`.

:func:`camera_config` checks every camera table (:func:`~pipeline.config.cameras.camera_table`)
and reads what :func:`pipeline.rig.camera_setup.load_cameras` builds the cameras from: the
backend and count, the virtual cameras' poses and intrinsics (resolutions and frame rates must
be ones a RealSense D400 offers, each camera inside the cube), their noise and the cube's look,
the reference markers and the markers' dictionary. Whether a virtual camera sees enough
reference markers is checked where it is built, since that needs it rendered. (Kept apart
from :mod:`pipeline.config.cameras`, which ``extract`` imports, because these types are the
simulator's and extract must not load :mod:`pipeline.rig`.)
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from pipeline._io import canonical_json
from pipeline.cameras.camera import Intrinsics
from pipeline.cameras.marker import MarkerPose
from pipeline.cameras.realsense import RealSenseConfig
from pipeline.config.cameras import (
    camera_table,
    cube_side,
    load_reference_markers,
    marker_dictionary,
    vector3,
)
from pipeline.config.keys import default
from pipeline.config.tables import from_table
from pipeline.errors import ConfigError
from pipeline.rig.noise import NoiseModel
from pipeline.rig.scene import Appearance, CubeGeometry
from pipeline.rig.virtual_camera import CameraPose, VirtualCameraConfig

__all__ = [
    "INTRINSIC_KEYS",
    "MAX_CAMERAS",
    "REALSENSE_FPS",
    "REALSENSE_RESOLUTIONS",
    "CameraConfig",
    "camera_config",
    "camera_count",
    "check_stream",
    "realsense_config",
]

# colour/depth stream sizes and rates of the D400 family (D405, D415, D435) at 8 or 16 bit
REALSENSE_RESOLUTIONS = (
    (320, 180),
    (320, 240),
    (424, 240),
    (480, 270),
    (640, 360),
    (640, 480),
    (848, 480),
    (960, 540),
    (1280, 720),
    (1920, 1080),
)
REALSENSE_FPS = (5, 6, 15, 30, 60, 90)
MAX_CAMERAS = 4

INTRINSIC_KEYS = ("fx", "fy", "ppx", "ppy", "distortion", "coeffs")
"""Keys of ``[cameras]`` that a ``[[cameras.poses]]`` entry may override for its camera."""


def _get(cam: dict[str, Any], key: str) -> Any:
    """``[cameras] key``, or its declared default."""
    return cam.get(key, default("cameras", key))


def check_stream(width: int, height: int, fps: float) -> None:
    """Refuse a stream a RealSense D400 camera does not offer.

    Raises:
        ConfigError: Unknown resolution or frame rate; the message lists the valid ones.
    """
    if (int(width), int(height)) not in REALSENSE_RESOLUTIONS:
        sizes = ", ".join(f"{w}x{h}" for w, h in REALSENSE_RESOLUTIONS)
        raise ConfigError(
            f"[cameras] resolution {width}x{height} is not a RealSense stream; use one of {sizes}"
        )
    if fps not in REALSENSE_FPS:
        raise ConfigError(
            f"[cameras] fps = {fps} is not a RealSense frame rate; use one of {list(REALSENSE_FPS)}"
        )


def camera_count(params: dict[str, Any], count: int | None = None) -> int:
    """The number of cameras: ``count``, else ``[cameras] count`` (default 2).

    Raises:
        ConfigError: Not an integer from 1 to MAX_CAMERAS.
    """
    n = (
        count
        if count is not None
        else camera_table(params).get("count", default("cameras", "count"))
    )
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= MAX_CAMERAS:
        raise ConfigError(f"[cameras] count must be 1 to {MAX_CAMERAS} (a whole number), got {n!r}")
    return n


@dataclass(frozen=True, eq=False)
class CameraConfig:
    """The cameras of ``[cameras*]``, checked: what :func:`pipeline.rig.camera_setup.load_cameras`
    builds them from.

    Attributes:
        backend: ``"virtual"`` or ``"realsense"``.
        count: Number of cameras, 1 to :data:`MAX_CAMERAS`.
        given: ``[cameras] count`` as given (None when absent: RealSense recordings then open
            one camera per file).
        seed: Noise seed of the virtual cameras.
        width: Width of every camera's colour and depth images [px].
        height: Height of every camera's colour and depth images [px].
        fps: Frame rate [Hz] (the record schedule's frame clock).
        min_reference_markers: Reference markers each virtual camera must see.
        poses: The virtual cameras, in camera order (``count`` of them; empty for RealSense).
        noise: The virtual sensor noise (``[cameras.noise]``); None for RealSense.
        appearance: How the virtual cube and finger look (``[cameras.scene]``); None for RealSense.
        cube_side: Inside side of the cube [m] (``[rig.cube] side``).
        reference_markers: The cube's reference markers (cube frame), by id.
        dictionary: The ArUco dictionary of every marker (``[rig.markers] dictionary``).
        realsense: Which RealSense devices or recordings (``[cameras.realsense]``); None for
            the virtual cameras.
        table_json: The ``[cameras]`` table as given, canonical JSON (:attr:`table` is a
            fresh copy).
    """

    backend: str
    count: int
    given: int | None
    seed: int
    width: int
    height: int
    fps: float
    min_reference_markers: int
    poses: tuple[VirtualCameraConfig, ...]
    noise: NoiseModel | None
    appearance: Appearance | None
    cube_side: float
    reference_markers: tuple[MarkerPose, ...]
    dictionary: str
    table_json: str
    realsense: RealSenseConfig | None = None

    @property
    def table(self) -> dict[str, Any]:
        """A fresh copy of the ``[cameras]`` table as given."""
        return json.loads(self.table_json)

    @property
    def cube(self) -> CubeGeometry:
        """The empty cube the virtual cameras sit in."""
        side = self.cube_side
        return CubeGeometry((side, side, side))


def _intrinsics(cam: dict[str, Any], pose_table: dict[str, Any], where: str) -> Intrinsics:
    width, height = int(_get(cam, "width")), int(_get(cam, "height"))
    fps = _get(cam, "fps")
    check_stream(width, height, fps)
    get = lambda key, fallback: pose_table.get(key, cam.get(key, fallback))  # noqa: E731  (per-camera override)
    scale = (
        height / 480.0
    )  # focal lengths are given for 480 rows (the vertical field of view is kept)
    try:
        return Intrinsics(
            width=width,
            height=height,
            fx=float(get("fx", default("cameras", "fx"))) * scale,
            fy=float(get("fy", default("cameras", "fy"))) * scale,
            ppx=float(get("ppx", (width - 1) / 2)),
            ppy=float(get("ppy", (height - 1) / 2)),
            model=str(get("distortion", default("cameras", "distortion"))),
            coeffs=tuple(get("coeffs", default("cameras", "coeffs"))),
        )
    except ValueError as e:
        raise ConfigError(f"{where}: {e}") from e


def _poses(cam: dict[str, Any], count: int, cube: CubeGeometry) -> tuple[VirtualCameraConfig, ...]:
    poses = cam.get("poses", [])
    if len(poses) < count:
        raise ConfigError(
            f"[cameras] count = {count} but only {len(poses)} [[cameras.poses]] are listed; add poses or lower count"
        )
    out = []
    for i, p in enumerate(poses[:count]):
        where = f"[[cameras.poses]] #{i}"
        try:
            pose = CameraPose.look_at(
                vector3(p, "position", where),
                vector3(p, "look_at", where),
                vector3(p, "up", where, default("cameras.poses", "up")),
            )
            out.append(
                VirtualCameraConfig(
                    serial=str(p.get("serial", f"virtual-{i}")),
                    intrinsics=_intrinsics(cam, p, where),
                    pose=pose,
                    depth_scale=float(_get(cam, "depth_scale")),
                    fps=float(_get(cam, "fps")),
                )
            )
        except ValueError as e:
            raise ConfigError(f"{where}: {e}") from e
        if not cube.contains(pose.position, margin=0.005):
            raise ConfigError(
                f"{where}: position {pose.position.tolist()} must lie inside the cube {list(cube.size)} [m] (5 mm from the walls)"
            )
    return tuple(out)


def realsense_config(table: dict[str, Any]) -> RealSenseConfig:
    """The :class:`~pipeline.cameras.realsense.RealSenseConfig` of the ``[cameras]`` table's
    ``[cameras.realsense]`` (every default when absent).

    Raises:
        ConfigError: An unknown key, or a bad value (serials and playback both given, ...).
    """
    return from_table(RealSenseConfig, table.get("realsense", {}), "cameras.realsense")


def camera_config(params: dict[str, Any]) -> CameraConfig:
    """The :class:`CameraConfig` of ``[cameras*]`` (``[rig.cube] side`` and ``[rig.markers]
    dictionary`` for the virtual cube).

    Raises:
        ConfigError: A table is missing, has an unknown key or sub-table, or a bad value (a
            stream no RealSense offers, a camera outside the cube, too few poses, ...).
    """
    cam = camera_table(params)
    given = cam.get("count")
    n = camera_count(params)
    backend = str(_get(cam, "backend"))
    if backend not in ("virtual", "realsense"):
        raise ConfigError(f"[cameras] backend must be 'virtual' or 'realsense', got {backend!r}")
    common = {
        "backend": backend,
        "count": n,
        "given": given,
        "seed": int(_get(cam, "seed")),
        "width": int(_get(cam, "width")),
        "height": int(_get(cam, "height")),
        "fps": float(_get(cam, "fps")),
        "min_reference_markers": int(_get(cam, "min_reference_markers")),
        "dictionary": marker_dictionary(params),
        "table_json": canonical_json(cam),
    }
    if backend == "realsense":
        check_stream(common["width"], common["height"], _get(cam, "fps"))
        return CameraConfig(
            realsense=realsense_config(cam),
            poses=(),
            noise=None,
            appearance=None,
            cube_side=cube_side(params),
            reference_markers=(),
            **common,
        )
    side = cube_side(params)
    table = cam.get("scene", {})
    try:
        appearance = Appearance(
            finger=tuple(table.get("finger_color", default("cameras.scene", "finger_color"))),
            light=tuple(table.get("light", default("cameras.scene", "light"))),
            ambient=float(table.get("ambient", default("cameras.scene", "ambient"))),
        )
        cube = CubeGeometry((side, side, side))
    except ValueError as e:
        raise ConfigError(f"[cameras.scene] or [rig.cube]: {e}") from e
    references = load_reference_markers(params)
    noise = from_table(NoiseModel, cam.get("noise", {}), "cameras.noise")
    return CameraConfig(
        poses=_poses(cam, n, cube),
        noise=noise,
        appearance=appearance,
        cube_side=side,
        reference_markers=references,
        **common,
    )
