"""Build the configured cameras from their :class:`~pipeline.config.rig_cameras.CameraConfig`.

``load_cameras(config)`` returns the cameras ``record`` drives: virtual ones (the default)
sharing one :class:`~pipeline.rig.scene.Scene`, or RealSense devices. Tell virtual cameras
what the finger looks like with :func:`show_finger` (a no-op for real cameras).

The tables are checked where the config is parsed (:mod:`pipeline.config.rig_cameras`:
resolutions and frame rates a RealSense D400 offers, cameras inside the cube, enough poses);
what needs a camera rendered is checked here: every virtual camera must see enough reference
markers to be registered.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

from pipeline.cameras.camera import Camera
from pipeline.config.rig_cameras import CameraConfig
from pipeline.errors import ConfigError
from pipeline.rig.scene import Scene
from pipeline.rig.state import FingerState
from pipeline.rig.virtual_camera import VirtualCamera

__all__ = ["load_cameras", "load_scene", "show_finger"]


def load_scene(config: CameraConfig) -> Scene:
    """A new empty cube (no finger shown yet) with its reference markers, as ``config`` describes.

    Raises:
        ConfigError: The scene refuses the markers (repeated ids, unknown dictionary).
    """
    try:
        return Scene(
            cube=config.cube,
            reference_markers=config.reference_markers,
            dictionary=config.dictionary,
            appearance=config.appearance,
        )
    except ValueError as e:
        raise ConfigError(f"[cameras.scene] or [rig.cube]: {e}") from e


def _virtual_cameras(
    config: CameraConfig, seed: int, clock: Callable[[], float] | None
) -> list[Camera]:
    scene = load_scene(config)
    cameras: list[Camera] = []
    for i, cam_config in enumerate(config.poses):
        camera = VirtualCamera(cam_config, scene, config.noise, seed=seed, index=i, clock=clock)
        seen = camera.visible_marker_ids(scene.reference_markers)
        if len(seen) < config.min_reference_markers:
            raise ConfigError(
                f"[[cameras.poses]] #{i} ({cam_config.serial}) sees {len(seen)} reference marker(s) {seen}, "
                f"needs {config.min_reference_markers} to be registered; "
                "aim it at the markered walls or add [cameras.reference_markers] it can see"
            )
        cameras.append(camera)
    return cameras


def load_cameras(
    config: CameraConfig,
    seed: int | None = None,
    clock: Callable[[], float] | None = None,
) -> list[Camera]:
    """The cameras of ``config``: ``backend = "virtual"`` (default) or ``"realsense"``.

    Args:
        config: The cameras (``Params.cameras``; ``Params.replace("cameras", count=n)`` for
            another number of them).
        seed: Noise seed of the virtual cameras; default ``[cameras] seed``.
        clock: Virtual cameras' timestamp source [s] (the simulation clock); default frame / fps.

    Raises:
        ConfigError: A virtual camera sees too few reference markers, or a bad RealSense setting.
        CameraError: A RealSense camera could not be opened.
    """
    if config.backend == "virtual":
        return _virtual_cameras(config, int(seed if seed is not None else config.seed), clock)
    from pipeline.cameras.realsense import RealSenseConfig, open_realsense_cameras

    realsense = config.realsense or RealSenseConfig()  # no [cameras.realsense]: every default
    size = (config.width, config.height)
    return list(open_realsense_cameras(realsense, size, int(config.fps), config.given))


def show_finger(cameras: Sequence[Camera], state: FingerState) -> None:
    """Make every virtual camera among ``cameras`` render the finger in ``state`` (real ones ignore it)."""
    for scene in {id(c.scene): c.scene for c in cameras if isinstance(c, VirtualCamera)}.values():
        scene.set_finger_state(state)
