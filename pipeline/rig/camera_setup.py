"""Build the configured cameras from the ``[cameras]`` tables of ``params.toml``.

``load_cameras(params)`` returns the cameras ``record`` drives: virtual ones (the default)
sharing one :class:`~pipeline.rig.scene.Scene`, or RealSense devices. Tell virtual cameras
what the finger looks like with :func:`show_finger` (a no-op for real cameras). The cube's
reference markers come from :func:`~pipeline.config.cameras.load_reference_markers`.

Every configuration is checked here, once, with errors that name the table and the fix:
resolutions and frame rates must be ones a RealSense D400 offers, and every virtual camera
must see enough reference markers to be registered. Each loader reads ``[cameras]`` through
:func:`~pipeline.config.cameras.camera_table`, which refuses an unknown key or sub-table
anywhere under ``[cameras]``, whichever backend is in use.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from pipeline.cameras.camera import Camera, Intrinsics
from pipeline.config import default, from_table
from pipeline.config.cameras import (
    camera_table,
    cube_side,
    load_reference_markers,
    marker_dictionary,
    vector3,
)
from pipeline.errors import ConfigError
from pipeline.rig.noise import NoiseModel
from pipeline.rig.scene import Appearance, CubeGeometry, Scene
from pipeline.rig.state import FingerState
from pipeline.rig.virtual_camera import CameraPose, VirtualCamera, VirtualCameraConfig

__all__ = [
    "REALSENSE_RESOLUTIONS",
    "REALSENSE_FPS",
    "camera_count",
    "check_stream",
    "load_scene",
    "load_noise",
    "load_cameras",
    "show_finger",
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


def load_scene(params: dict[str, Any]) -> Scene:
    """The empty cube (``[rig.cube]``) with its reference markers, from ``[cameras]`` and ``[cameras.scene]``."""
    cam = camera_table(params)
    side = cube_side(params)
    table = cam.get("scene", {})
    try:
        appearance = Appearance(
            finger=tuple(table.get("finger_color", default("cameras.scene", "finger_color"))),
            light=tuple(table.get("light", default("cameras.scene", "light"))),
            ambient=float(table.get("ambient", default("cameras.scene", "ambient"))),
        )
        return Scene(
            cube=CubeGeometry((side, side, side)),
            reference_markers=load_reference_markers(params),
            dictionary=marker_dictionary(params),
            appearance=appearance,
        )
    except ValueError as e:
        raise ConfigError(f"[cameras.scene] or [rig.cube]: {e}") from e


def load_noise(params: dict[str, Any]) -> NoiseModel:
    """The sensor noise model from ``[cameras.noise]`` (defaults for missing keys)."""
    return from_table(NoiseModel, camera_table(params).get("noise", {}), "cameras.noise")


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


def _virtual_cameras(
    params: dict[str, Any], seed: int, count: int, clock: Callable[[], float] | None
) -> list[Camera]:
    cam = camera_table(params)
    poses = cam.get("poses", [])
    if len(poses) < count:
        raise ConfigError(
            f"[cameras] count = {count} but only {len(poses)} [[cameras.poses]] are listed; add poses or lower count"
        )
    scene, noise = load_scene(params), load_noise(params)
    need = int(_get(cam, "min_reference_markers"))
    cameras: list[Camera] = []
    for i, p in enumerate(poses[:count]):
        where = f"[[cameras.poses]] #{i}"
        try:
            pose = CameraPose.look_at(
                vector3(p, "position", where),
                vector3(p, "look_at", where),
                vector3(p, "up", where, default("cameras.poses", "up")),
            )
            config = VirtualCameraConfig(
                serial=str(p.get("serial", f"virtual-{i}")),
                intrinsics=_intrinsics(cam, p, where),
                pose=pose,
                depth_scale=float(_get(cam, "depth_scale")),
                fps=float(_get(cam, "fps")),
            )
        except ValueError as e:
            raise ConfigError(f"{where}: {e}") from e
        if not scene.cube.contains(pose.position, margin=0.005):
            raise ConfigError(
                f"{where}: position {pose.position.tolist()} must lie inside the cube {list(scene.cube.size)} [m] (5 mm from the walls)"
            )
        camera = VirtualCamera(config, scene, noise, seed=seed, index=i, clock=clock)
        seen = camera.visible_marker_ids(scene.reference_markers)
        if len(seen) < need:
            raise ConfigError(
                f"{where} ({config.serial}) sees {len(seen)} reference marker(s) {seen}, needs {need} to be registered; "
                "aim it at the markered walls or add [cameras.reference_markers] it can see"
            )
        cameras.append(camera)
    return cameras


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


def load_cameras(
    params: dict[str, Any],
    seed: int | None = None,
    count: int | None = None,
    clock: Callable[[], float] | None = None,
) -> list[Camera]:
    """The cameras of ``[cameras]``: ``backend = "virtual"`` (default) or ``"realsense"``.

    Args:
        params: Parsed ``params.toml``.
        seed: Noise seed of the virtual cameras; default ``[cameras] seed``.
        count: Number of cameras (1-4); default ``[cameras] count`` (for RealSense recordings,
            ``[cameras.realsense] playback``: one camera per file).
        clock: Virtual cameras' timestamp source [s] (the simulation clock); default frame / fps.

    Raises:
        ConfigError: Any bad setting (the message names it and the fix).
        CameraError: A RealSense camera could not be opened.
    """
    cam = camera_table(params)
    given = count if count is not None else cam.get("count")  # realsense: None = every camera
    n = camera_count(params, count)
    backend = str(_get(cam, "backend"))
    if backend == "virtual":
        return _virtual_cameras(
            params, int(seed if seed is not None else _get(cam, "seed")), n, clock
        )
    if backend == "realsense":
        from pipeline.cameras.realsense import open_realsense_cameras

        check_stream(int(_get(cam, "width")), int(_get(cam, "height")), _get(cam, "fps"))
        return list(open_realsense_cameras(cam, None if given is None else n))
    raise ConfigError(f"[cameras] backend must be 'virtual' or 'realsense', got {backend!r}")


def show_finger(cameras: Sequence[Camera], state: FingerState) -> None:
    """Make every virtual camera among ``cameras`` render the finger in ``state`` (real ones ignore it)."""
    for scene in {id(c.scene): c.scene for c in cameras if isinstance(c, VirtualCamera)}.values():
        scene.set_finger_state(state)
