"""Intel RealSense D400 cameras behind the :class:`~pipeline.rig.camera.Camera` interface.

Uses pyrealsense2 (``pip install 'softik[realsense]'``), imported only when a RealSense camera
is opened, so softik works without it. Per device: colour (``rgb8``) and depth (``z16``)
streams at the configured size and rate, depth aligned to colour with ``rs.align``, the depth
scale of the depth sensor and the colour stream's intrinsics (which hold for the aligned
depth). Several cameras are opened by serial; with ``sync`` the first is the hardware-sync
master (``inter_cam_sync_mode`` 1) and the others slaves (2), set before the pipelines start,
as Intel's multi-camera white paper requires. Timestamps come with their domain
(``hardware_clock``, ``system_time`` or ``global_time``) and are converted from ms to s.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence
from types import ModuleType
from typing import Any

import numpy as np

from pipeline.errors import CameraError
from pipeline.rig.camera import DISTORTION_MODELS, Intrinsics, RGBDFrame

__all__ = [
    "import_pyrealsense2",
    "intrinsics_from_realsense",
    "frame_from_arrays",
    "RealSenseCamera",
    "open_realsense_cameras",
    "REALSENSE_KEYS",
]

INSTALL = "pip install 'softik[realsense]'"
SYNC_MASTER, SYNC_SLAVE = 1, 2
REALSENSE_KEYS = ("serials", "sync", "timeout")
"""The keys of ``[cameras.realsense]``."""


def import_pyrealsense2() -> ModuleType:
    """The pyrealsense2 module, or a CameraError telling how to install it."""
    try:
        return importlib.import_module("pyrealsense2")
    except ImportError as e:
        raise CameraError(
            f"the RealSense backend needs pyrealsense2, which is not installed; run: {INSTALL}"
        ) from e


def _enum_name(value: object) -> str:
    """``rs.distortion.brown_conrady`` -> ``"brown_conrady"`` (pybind11 enums print as Type.name)."""
    return str(value).rsplit(".", 1)[-1]


def intrinsics_from_realsense(intr: Any) -> Intrinsics:
    """Convert an ``rs2_intrinsics`` (width, height, fx, fy, ppx, ppy, model, coeffs).

    Raises:
        CameraError: A distortion model softik does not implement (e.g. ``kannala_brandt4``).
    """
    model = _enum_name(intr.model)
    if model not in DISTORTION_MODELS:
        raise CameraError(
            f"RealSense reports distortion model {model!r}; softik handles {DISTORTION_MODELS}"
        )
    return Intrinsics(
        width=int(intr.width),
        height=int(intr.height),
        fx=float(intr.fx),
        fy=float(intr.fy),
        ppx=float(intr.ppx),
        ppy=float(intr.ppy),
        model=model,
        coeffs=tuple(float(c) for c in intr.coeffs),
    )


def frame_from_arrays(
    color: np.ndarray,
    depth: np.ndarray,
    intrinsics: Intrinsics,
    depth_scale: float,
    serial: str,
    frame_number: int,
    timestamp_ms: float,
    domain: object,
) -> RGBDFrame:
    """Build an :class:`RGBDFrame` from the arrays of an aligned RealSense frameset.

    Args:
        color: ``rgb8`` colour data, shape (H, W, 3).
        depth: ``z16`` depth aligned to colour, shape (H, W).
        intrinsics: Colour intrinsics.
        depth_scale: Metres per depth unit of the depth sensor.
        serial: Device serial.
        frame_number: Colour frame number.
        timestamp_ms: Colour frame timestamp [ms], as librealsense gives it.
        domain: The frame's timestamp domain (``rs.timestamp_domain`` or its name).

    Raises:
        CameraError: The arrays do not match the intrinsics or have the wrong type.
    """
    color = np.asarray(color)
    depth = np.asarray(depth)
    want = (intrinsics.height, intrinsics.width)
    if color.dtype != np.uint8 or color.shape != (*want, 3):
        raise CameraError(
            f"RealSense {serial}: colour frame is {color.dtype} {color.shape}, expected uint8 {(*want, 3)} (rgb8)"
        )
    if depth.dtype != np.uint16 or depth.shape != want:
        raise CameraError(
            f"RealSense {serial}: depth frame is {depth.dtype} {depth.shape}, expected uint16 {want} aligned to colour"
        )
    return RGBDFrame(
        color=color.copy(),
        depth=depth.copy(),
        depth_scale=float(depth_scale),
        intrinsics=intrinsics,
        serial=str(serial),
        frame_number=int(frame_number),
        timestamp=float(timestamp_ms) / 1000.0,
        timestamp_domain=_enum_name(domain),
    )


class RealSenseCamera:
    """One RealSense device streaming aligned colour and depth.

    Args:
        serial: Device serial number.
        width: Stream width [px].
        height: Stream height [px].
        fps: Frame rate [Hz].
        sync_mode: ``inter_cam_sync_mode`` to set before starting (0 default, 1 master, 2 slave),
            or ``None`` to leave it.
        timeout: Seconds to wait for a frame.
        rs: The pyrealsense2 module (tests pass a stand-in).
    """

    def __init__(
        self,
        serial: str,
        width: int,
        height: int,
        fps: int,
        sync_mode: int | None = None,
        timeout: float = 5.0,
        rs: ModuleType | None = None,
    ):
        self._rs = rs or import_pyrealsense2()
        self.serial = str(serial)
        self._timeout_ms = int(timeout * 1000)
        rs = self._rs
        try:
            ctx = rs.context()
            devices = {d.get_info(rs.camera_info.serial_number): d for d in ctx.query_devices()}
            if self.serial not in devices:
                raise CameraError(
                    f"no RealSense camera with serial {self.serial}; connected: {sorted(devices)}"
                )
            device = devices[self.serial]
            if sync_mode is not None:
                sensor = device.first_depth_sensor()
                if sensor.supports(rs.option.inter_cam_sync_mode):
                    sensor.set_option(rs.option.inter_cam_sync_mode, float(sync_mode))
            config = rs.config()
            config.enable_device(self.serial)
            config.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
            config.enable_stream(rs.stream.color, width, height, rs.format.rgb8, fps)
            self._pipeline = rs.pipeline(ctx)
            profile = self._pipeline.start(config)
            self._depth_scale = float(profile.get_device().first_depth_sensor().get_depth_scale())
            color_profile = profile.get_stream(rs.stream.color).as_video_stream_profile()
            self._intrinsics = intrinsics_from_realsense(color_profile.get_intrinsics())
            self._align = rs.align(rs.stream.color)
        except CameraError:
            raise
        except RuntimeError as e:  # librealsense raises RuntimeError subclasses
            raise CameraError(
                f"RealSense {self.serial}: could not start {width}x{height} @ {fps} Hz: {e}"
            ) from e

    @property
    def intrinsics(self) -> Intrinsics:
        """Colour intrinsics (also those of the aligned depth)."""
        return self._intrinsics

    @property
    def depth_scale(self) -> float:
        """Metres per depth unit."""
        return self._depth_scale

    def capture(self) -> RGBDFrame:
        """Wait for the next frameset, align depth to colour and return it."""
        try:
            frames = self._align.process(self._pipeline.wait_for_frames(self._timeout_ms))
        except RuntimeError as e:
            raise CameraError(
                f"RealSense {self.serial}: no frame within {self._timeout_ms} ms: {e}"
            ) from e
        color, depth = frames.get_color_frame(), frames.get_depth_frame()
        if not color or not depth:
            raise CameraError(f"RealSense {self.serial}: frameset lacks colour or depth")
        return frame_from_arrays(
            np.asanyarray(color.get_data()),
            np.asanyarray(depth.get_data()),
            self._intrinsics,
            self._depth_scale,
            self.serial,
            color.get_frame_number(),
            color.get_timestamp(),
            color.get_frame_timestamp_domain(),
        )

    def close(self) -> None:
        """Stop streaming."""
        try:
            self._pipeline.stop()
        except RuntimeError:
            pass


def open_realsense_cameras(
    table: dict[str, Any], count: int, rs: ModuleType | None = None
) -> Sequence[RealSenseCamera]:
    """Open ``count`` RealSense cameras as configured in ``[cameras]`` and ``[cameras.realsense]``.

    Raises:
        CameraError: pyrealsense2 missing, too few devices, or a device failed to start.
    """
    rs = rs or import_pyrealsense2()
    cfg = table.get("realsense", {})
    serials = [str(s) for s in cfg.get("serials", [])]
    if not serials:
        serials = sorted(
            d.get_info(rs.camera_info.serial_number) for d in rs.context().query_devices()
        )
    if len(serials) < count:
        raise CameraError(
            f"[cameras] count = {count} but only {len(serials)} RealSense camera(s) found: {serials}"
        )
    sync = bool(cfg.get("sync", True)) and count > 1
    cams = []
    for i, serial in enumerate(serials[:count]):
        mode = (SYNC_MASTER if i == 0 else SYNC_SLAVE) if sync else None
        cams.append(
            RealSenseCamera(
                serial,
                int(table.get("width", 640)),
                int(table.get("height", 480)),
                int(table.get("fps", 30)),
                sync_mode=mode,
                timeout=float(cfg.get("timeout", 5.0)),
                rs=rs,
            )
        )
    return cams
