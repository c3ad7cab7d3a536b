"""Intel RealSense D400 cameras behind the :class:`~pipeline.cameras.camera.Camera` interface.

Uses pyrealsense2 (a dev extra on Linux x86-64, ``pip install 'softik[realsense]'``
elsewhere), imported only when a RealSense camera is opened, so softik works without it. The
same code opens a live device (by serial) and a recording made with Intel's viewer or
``rs.recorder`` (``[cameras.realsense] playback``, one ``.db3``/``.bag`` file per camera):

- an ``rs.pipeline`` streams colour (``rgb8``) and depth (``z16``), at the configured size and
  rate for a device, as recorded for a file;
- ``rs.align(rs.stream.color)`` maps depth onto the colour image. Each depth pixel's corners
  are deprojected with the depth intrinsics, moved by the depth-to-colour extrinsics and
  projected with the colour intrinsics; the pixels they span get the depth pixel's own z16
  value, the nearest one where several land (``src/proc/align.cpp``). So the colour stream's
  intrinsics hold for the aligned depth, and its values are z in the depth sensor's frame;
- the depth scale comes from the depth sensor (``get_depth_scale``), the timestamp domain from
  the colour frame (``hardware_clock``, ``system_time`` or ``global_time``), timestamps are
  converted from ms to s;
- the pipeline completes a frameset with the last frame of a stream that did not arrive
  (``src/pipeline/aggregator.cpp``), so :meth:`RealSenseCamera.capture` skips a frameset whose
  colour and depth timestamps are half a frame or more apart, the SDK's own test for two frames
  of one instant (``timestamp_composite_matcher::are_equivalent`` in ``src/sync.cpp``);
- librealsense stores intrinsics and depth units as float32, so each is read back as the
  shortest decimal that rounds to that float32 (``0.001``, not ``0.0010000000474974513``).

A recording is played back not in real time (``set_real_time(False)``, set on the resolved
device before the pipeline starts), so every recorded frame is delivered and none is dropped
(``playback_device::try_looping``: with real time off, frames are blocking and there is no
sleep). Several live cameras are opened by serial; with ``sync`` the first is the
hardware-sync master (``inter_cam_sync_mode`` 1) and the others slaves (2), set before the
pipelines start, as Intel's multi-camera white paper requires. Recordings have no sync option.
"""

from __future__ import annotations

import ctypes
import importlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from pipeline.cameras.camera import DISTORTION_MODELS, Intrinsics, RGBDFrame
from pipeline.config import default, keys_of
from pipeline.errors import CameraError, ConfigError

__all__ = [
    "import_pyrealsense2",
    "intrinsics_from_realsense",
    "frame_from_arrays",
    "RealSenseConfig",
    "RealSenseCamera",
    "open_realsense_cameras",
    "REALSENSE_KEYS",
]

INSTALL = "pip install 'softik[realsense]'"
SYNC_MASTER, SYNC_SLAVE = 1, 2


@dataclass(frozen=True)
class RealSenseConfig:
    """``[cameras.realsense]``: which devices or recordings to open.

    Attributes:
        serials: Devices to open, in camera order; empty: every connected device, by serial.
        sync: Hardware sync of several live devices (first master, others slaves).
        timeout: Seconds to wait for a frame.
        playback: Recordings (``.db3`` or ``.bag``) to play in place of devices, one camera per
            file, in camera order; paths relative to the working directory.
    """

    serials: tuple[str, ...] = default("cameras.realsense", "serials")
    sync: bool = default("cameras.realsense", "sync")
    timeout: float = default("cameras.realsense", "timeout")
    playback: tuple[str, ...] = default("cameras.realsense", "playback")

    def __post_init__(self) -> None:
        for name in ("serials", "playback"):
            value = getattr(self, name)
            if isinstance(value, str) or not isinstance(value, Sequence):
                raise ValueError(f"{name} must be a list of strings, got {value!r}")
            object.__setattr__(self, name, tuple(str(v) for v in value))
        if not float(self.timeout) > 0:
            raise ValueError(f"timeout must be positive [s], got {self.timeout!r}")
        if self.serials and self.playback:
            raise ValueError("give serials (live devices) or playback (recordings), not both")


REALSENSE_KEYS = keys_of("cameras.realsense")
"""The keys of ``[cameras.realsense]`` (the fields of :class:`RealSenseConfig`)."""


def _load_libusb() -> bool:
    """Load the libusb-1.0 that the libusb-package wheel ships, for pyrealsense2 to link to."""
    try:
        import libusb_package  # type: ignore[import-untyped]
    except ImportError:
        return False
    path = libusb_package.get_library_path()
    if path is None:
        return False
    ctypes.CDLL(str(path), mode=ctypes.RTLD_GLOBAL)
    return True


def import_pyrealsense2() -> ModuleType:
    """The pyrealsense2 module, or a CameraError telling what to install.

    pyrealsense2's wheel links to libusb-1.0 without shipping it. Where the system has none,
    the library of the ``libusb-package`` wheel is loaded first (``RTLD_GLOBAL``, so the
    extension module's dynamic linker finds the symbols already loaded).
    """
    try:
        return importlib.import_module("pyrealsense2")
    except ImportError as e:
        if "libusb" not in str(e):
            raise CameraError(
                f"the RealSense backend needs pyrealsense2, which is not installed; run: {INSTALL}"
            ) from e
        if not _load_libusb():
            raise CameraError(
                "pyrealsense2 needs libusb-1.0, which this system lacks; run: pip install "
                "libusb-package (or apt-get install libusb-1.0-0)"
            ) from e
    try:
        return importlib.import_module("pyrealsense2")
    except ImportError as e:
        raise CameraError(f"pyrealsense2 could not be loaded: {e}; reinstall it: {INSTALL}") from e


def _enum_name(value: object) -> str:
    """``rs.distortion.brown_conrady`` -> ``"brown_conrady"`` (pybind11 enums print as Type.name)."""
    return str(value).rsplit(".", 1)[-1]


def _f32(value: float) -> float:
    """The shortest decimal that rounds to the float32 ``value`` (librealsense stores float32)."""
    return float(str(np.float32(value)))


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
        fx=_f32(intr.fx),
        fy=_f32(intr.fy),
        ppx=_f32(intr.ppx),
        ppy=_f32(intr.ppy),
        model=model,
        coeffs=tuple(_f32(c) for c in intr.coeffs),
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


def _recorded_streams(rs: ModuleType, path: Path) -> set[tuple[str, str]]:
    """The (stream, format) pairs a recording holds, e.g. ``("depth", "z16")``.

    Raises:
        CameraError: The file is missing or not a RealSense recording (one line, naming it).
    """
    if not path.is_file():
        raise CameraError(
            f"[cameras.realsense] playback: {path} does not exist; give the path of a .db3 or .bag "
            "recording (relative to the working directory)"
        )
    try:
        device = rs.context().load_device(str(path))
        streams = {
            (_enum_name(p.stream_type()), _enum_name(p.format()))
            for s in device.query_sensors()
            for p in s.get_stream_profiles()
        }
    except RuntimeError as e:
        raise CameraError(
            f"[cameras.realsense] playback: {path} is not a RealSense recording ({e}); "
            "give a .db3 or .bag file recorded by realsense-viewer or rs.recorder"
        ) from e
    for stream, fmt in (("depth", "z16"), ("color", "rgb8")):
        if (stream, fmt) not in streams:
            raise CameraError(
                f"[cameras.realsense] playback: {path} holds no {stream} stream in {fmt} "
                f"(it has {sorted(f'{s} {f}' for s, f in streams)}); record depth (z16) and "
                "colour (rgb8) together"
            )
    return streams


class RealSenseCamera:
    """One RealSense device, or one recording of one, streaming aligned colour and depth.

    Args:
        serial: Device serial number (ignored with ``playback``: the file's device is used).
        width: Stream width [px] (a recording streams as recorded).
        height: Stream height [px].
        fps: Frame rate [Hz].
        sync_mode: ``inter_cam_sync_mode`` to set before starting (0 default, 1 master, 2 slave),
            or ``None`` to leave it (always for a recording).
        timeout: Seconds to wait for a frame.
        playback: A recording to play in place of a device.
        rs: The pyrealsense2 module (tests may pass a stand-in).
    """

    def __init__(
        self,
        serial: str,
        width: int,
        height: int,
        fps: int,
        sync_mode: int | None = None,
        timeout: float = 5.0,
        playback: str | Path | None = None,
        rs: ModuleType | None = None,
    ):
        self._rs = rs = rs or import_pyrealsense2()
        self.playback = None if playback is None else Path(playback)
        self.serial = str(serial)
        self._timeout_ms = int(timeout * 1000)
        where = f"RealSense {self.serial}" if self.playback is None else f"{self.playback}"
        try:
            ctx = rs.context()
            config = rs.config()
            if self.playback is None:
                self._select_device(ctx, config, sync_mode)
                config.enable_stream(rs.stream.depth, width, height, rs.format.z16, fps)
                config.enable_stream(rs.stream.color, width, height, rs.format.rgb8, fps)
            else:
                _recorded_streams(rs, self.playback)
                config.enable_device_from_file(str(self.playback), repeat_playback=False)
                # stream index -1 and size and rate 0: as recorded (rs_config.hpp)
                config.enable_stream(rs.stream.depth, -1, 0, 0, rs.format.z16, 0)
                config.enable_stream(rs.stream.color, -1, 0, 0, rs.format.rgb8, 0)
            self._pipeline = rs.pipeline(ctx)
            if self.playback is not None:
                # the pipeline starts the device that config.resolve() chose, so the playback is
                # not real time from its first frame
                resolved = config.resolve(rs.pipeline_wrapper(self._pipeline))
                resolved.get_device().as_playback().set_real_time(False)
            profile = self._pipeline.start(config)
            device = profile.get_device()
            if self.playback is not None:
                self.serial = str(device.get_info(rs.camera_info.serial_number))
            self._depth_scale = _f32(device.first_depth_sensor().get_depth_scale())
            color_profile = profile.get_stream(rs.stream.color).as_video_stream_profile()
            self._intrinsics = intrinsics_from_realsense(color_profile.get_intrinsics())
            self._gap_ms = 1000.0 / float(color_profile.fps())
            self._align = rs.align(rs.stream.color)
            self._last: tuple[int, int] | None = None  # frame numbers of the last pair returned
        except CameraError:
            raise
        except RuntimeError as e:  # librealsense raises RuntimeError subclasses
            stream = "as recorded" if self.playback else f"{width}x{height} @ {fps} Hz"
            raise CameraError(f"{where}: could not start {stream}: {e}") from e

    def _select_device(self, ctx: Any, config: Any, sync_mode: int | None) -> None:
        """Find the live device by serial, set its sync mode and make ``config`` use it."""
        rs = self._rs
        devices = {d.get_info(rs.camera_info.serial_number): d for d in ctx.query_devices()}
        if self.serial not in devices:
            raise CameraError(
                f"no RealSense camera with serial {self.serial}; connected: {sorted(devices)}"
            )
        if sync_mode is not None:
            sensor = devices[self.serial].first_depth_sensor()
            if sensor.supports(rs.option.inter_cam_sync_mode):
                sensor.set_option(rs.option.inter_cam_sync_mode, float(sync_mode))
        config.enable_device(self.serial)

    @property
    def intrinsics(self) -> Intrinsics:
        """Colour intrinsics (also those of the aligned depth)."""
        return self._intrinsics

    @property
    def depth_scale(self) -> float:
        """Metres per depth unit."""
        return self._depth_scale

    def _wait(self) -> Any:
        try:
            return self._pipeline.wait_for_frames(self._timeout_ms)
        except RuntimeError as e:
            end = " (the end of the recording?)" if self.playback else ""
            raise CameraError(
                f"RealSense {self.serial}: no frame within {self._timeout_ms} ms{end}: {e}"
            ) from e

    def capture(self) -> RGBDFrame:
        """Wait for the next frameset whose colour and depth are of one instant and not
        returned before, align depth to colour and return it."""
        while True:
            frames = self._wait()
            color, depth = frames.get_color_frame(), frames.get_depth_frame()
            if not color or not depth:
                raise CameraError(f"RealSense {self.serial}: frameset lacks colour or depth")
            numbers = (color.get_frame_number(), depth.get_frame_number())
            if numbers != self._last and (
                abs(color.get_timestamp() - depth.get_timestamp()) < self._gap_ms / 2
            ):
                self._last = numbers
                break
        aligned = self._align.process(frames)
        color, depth = aligned.get_color_frame(), aligned.get_depth_frame()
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
    config: RealSenseConfig,
    size: tuple[int, int],
    fps: int,
    count: int | None,
    rs: ModuleType | None = None,
) -> Sequence[RealSenseCamera]:
    """Open the RealSense cameras (or recordings) of ``config``, streaming at ``size`` and ``fps``.

    Args:
        config: Which devices or recordings (``[cameras.realsense]``, ``CameraConfig.realsense``).
        size: Width and height of the colour and depth streams [px] (``[cameras]``).
        fps: Frame rate of the streams [Hz] (``[cameras] fps``).
        count: Number of cameras (``[cameras] count`` as given); None: one per recording, or
            ``[cameras] count``'s default for devices.
        rs: The pyrealsense2 module (default: imported).

    Raises:
        ConfigError: A ``count`` that is not the number of playback files.
        CameraError: pyrealsense2 missing, too few devices, a bad recording, or a device failed
            to start.
    """
    width, height = (int(v) for v in size)
    fps = int(fps)
    if config.playback:
        if count is not None and count != len(config.playback):
            raise ConfigError(
                f"[cameras] count = {count} but [cameras.realsense] playback lists {len(config.playback)} "
                f"file(s), one camera each; remove count or make it {len(config.playback)}"
            )
        rs = rs or import_pyrealsense2()
        return _open_all(
            lambda i: RealSenseCamera(
                f"playback-{i}",
                width,
                height,
                fps,
                timeout=config.timeout,
                playback=config.playback[i],
                rs=rs,
            ),
            len(config.playback),
        )
    n = int(count if count is not None else default("cameras", "count"))
    rs = rs or import_pyrealsense2()
    serials = list(config.serials) or sorted(
        d.get_info(rs.camera_info.serial_number) for d in rs.context().query_devices()
    )
    if len(serials) < n:
        raise CameraError(
            f"[cameras] count = {n} but only {len(serials)} RealSense camera(s) found: {serials}"
        )
    sync = config.sync and n > 1
    return _open_all(
        lambda i: RealSenseCamera(
            serials[i],
            width,
            height,
            fps,
            sync_mode=(SYNC_MASTER if i == 0 else SYNC_SLAVE) if sync else None,
            timeout=config.timeout,
            rs=rs,
        ),
        n,
    )


def _open_all(open_one: Any, n: int) -> list[RealSenseCamera]:
    """Open cameras 0..n-1, closing those already open if one fails."""
    cams: list[RealSenseCamera] = []
    try:
        for i in range(n):
            cams.append(open_one(i))
    except BaseException:
        for c in cams:
            c.close()
        raise
    return cams
