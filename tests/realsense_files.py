"""RealSense recordings made by Intel's SDK from virtual-camera frames, for the backend's tests.

Frames of :class:`~pipeline.rig.virtual_camera.VirtualCamera` go into an ``rs.software_device``
with a depth and a colour sensor (as a D400 has), which ``rs.recorder`` writes to a ``.db3``
file (rosbag2 on SQLite, as pyrealsense2 2.59 writes it); the backend plays the file back like a
device. The software device follows ``examples/software-device`` of librealsense: a video
stream per sensor with its intrinsics, the depth units as a read-only option of the depth
sensor, and depth-to-colour extrinsics registered between the two stream profiles.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pipeline.cameras.camera import Intrinsics, RGBDFrame
from pipeline.cameras.realsense import import_pyrealsense2
from pipeline.rig.noise import NoiseModel
from pipeline.rig.scene import Scene
from pipeline.rig.virtual_camera import CameraPose, VirtualCamera, VirtualCameraConfig

__all__ = ["IDENTITY", "virtual_frames", "write_recording"]

IDENTITY = (np.eye(3), np.zeros(3))
"""Depth-to-colour extrinsics of a camera whose depth is already in the colour frame."""


def virtual_frames(
    intrinsics: Intrinsics,
    n: int,
    *,
    serial: str = "virtual-0",
    depth_scale: float = 1e-4,
    start: float = 12.5,
    fps: float = 30.0,
) -> list[RGBDFrame]:
    """``n`` exact frames of a virtual camera looking into the empty cube.

    The cube does not move, so each frame's colour carries its frame number in its top-left
    pixel: a frame played back can be told from the others by its pixels.

    Args:
        intrinsics: The camera's colour intrinsics (and image size).
        n: Number of frames.
        serial: The virtual camera's serial.
        depth_scale: Metres per depth unit.
        start: Timestamp of the first frame [s]; the next ones follow at ``1 / fps``.
        fps: Frame rate [Hz].
    """
    pose = CameraPose.look_at(np.array([0.0, -0.12, 0.2]), np.array([0.0, 0.15, 0.14]))
    times = iter(start + k / fps for k in range(n))
    config = VirtualCameraConfig(serial, intrinsics, pose, depth_scale=depth_scale, fps=fps)
    camera = VirtualCamera(config, Scene(), NoiseModel(enabled=False), clock=lambda: next(times))
    frames = []
    for _ in range(n):
        f = camera.capture()
        color = f.color.copy()
        color[0, 0] = (f.frame_number, 255 - f.frame_number, 7)
        frames.append(dataclasses.replace(f, color=color))
    return frames


def _rs_intrinsics(rs, intr: Intrinsics):
    out = rs.intrinsics()
    out.width, out.height = intr.width, intr.height
    out.fx, out.fy, out.ppx, out.ppy = intr.fx, intr.fy, intr.ppx, intr.ppy
    out.model = getattr(rs.distortion, intr.model)
    out.coeffs = list(intr.coeffs)
    return out


def _stream(rs, kind, uid: int, fmt, bpp: int, intr: Intrinsics, fps: int):
    s = rs.video_stream()
    s.type, s.index, s.uid = kind, 0, uid
    s.width, s.height, s.fps, s.bpp, s.fmt = intr.width, intr.height, fps, bpp, fmt
    s.intrinsics = _rs_intrinsics(rs, intr)
    return s


def write_recording(
    path: Path,
    frames: Sequence[RGBDFrame],
    *,
    serial: str,
    domain: str = "hardware_clock",
    fps: int = 30,
    depth: Sequence[np.ndarray] | None = None,
    depth_intrinsics: Intrinsics | None = None,
    extrinsics: tuple[np.ndarray, np.ndarray] = IDENTITY,
    streams: tuple[str, ...] = ("depth", "color"),
) -> Path:
    """Record ``frames`` through a software device to ``path`` (``.db3``) with ``rs.recorder``.

    Args:
        path: The recording to write.
        frames: Colour and depth, frame number, timestamp [s] and depth scale of each frame.
        serial: The software device's serial number.
        domain: The frames' timestamp domain (an ``rs.timestamp_domain`` name).
        fps: The streams' frame rate [Hz].
        depth: Depth images to record in place of the frames' own (uint16, shape of
            ``depth_intrinsics``), e.g. depth in the depth sensor's frame.
        depth_intrinsics: The depth stream's intrinsics; default the colour intrinsics.
        extrinsics: Depth-to-colour rotation (3, 3) and translation [m] (3,).
        streams: The streams to record (tests leave one out).
    """
    rs = import_pyrealsense2()
    colour_intr = frames[0].intrinsics
    depth_intr = depth_intrinsics or colour_intr
    device = rs.software_device()
    device.register_info(rs.camera_info.serial_number, serial)
    device.register_info(rs.camera_info.name, "softik software device")
    sensors, profiles = {}, {}
    if "depth" in streams:
        sensors["depth"] = device.add_sensor("Depth")
        profiles["depth"] = sensors["depth"].add_video_stream(
            _stream(rs, rs.stream.depth, 0, rs.format.z16, 2, depth_intr, fps)
        )
        sensors["depth"].add_read_only_option(rs.option.depth_units, frames[0].depth_scale)
    if "color" in streams:
        sensors["color"] = device.add_sensor("Color")
        profiles["color"] = sensors["color"].add_video_stream(
            _stream(rs, rs.stream.color, 1, rs.format.rgb8, 3, colour_intr, fps)
        )
    if len(profiles) == 2:
        e = rs.extrinsics()
        e.rotation = [float(v) for v in np.asarray(extrinsics[0]).T.ravel()]  # column-major
        e.translation = [float(v) for v in extrinsics[1]]
        profiles["depth"].register_extrinsics_to(profiles["color"], e)
    if path.exists():
        path.unlink()
    recorder = rs.recorder(str(path), device)
    queue = rs.frame_queue(2 * len(frames) + 2)
    for name, sensor in sensors.items():
        sensor.open(profiles[name])
        sensor.start(queue)
    kept = []  # the SDK reads the pixels when the frame is dispatched
    for i, f in enumerate(frames):
        images = {"depth": f.depth if depth is None else depth[i], "color": f.color}
        for name, sensor in sensors.items():
            pixels = np.ascontiguousarray(images[name])
            kept.append(pixels)
            frame = rs.software_video_frame()
            frame.pixels = pixels
            frame.bpp = pixels.itemsize * (3 if pixels.ndim == 3 else 1)
            frame.stride = frame.bpp * pixels.shape[1]
            frame.timestamp = f.timestamp * 1000.0
            frame.domain = getattr(rs.timestamp_domain, domain)
            frame.frame_number = f.frame_number
            frame.profile = profiles[name].as_video_stream_profile()
            if name == "depth":
                frame.depth_units = f.depth_scale
            sensor.on_video_frame(frame)
    for _ in range(len(frames) * len(sensors)):  # a frame reaches the queue once recorded
        queue.wait_for_frame(10_000)
    for sensor in sensors.values():
        sensor.stop()
        sensor.close()
    del recorder  # the file is complete once the recorder is gone
    return path
