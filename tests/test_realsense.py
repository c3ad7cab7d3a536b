"""The RealSense backend, without hardware: frame conversion and start-up order on a stand-in module."""

from __future__ import annotations

import enum
from types import SimpleNamespace

import numpy as np
import pytest

from pipeline.errors import CameraError
from pipeline.rig.realsense import (
    frame_from_arrays,
    intrinsics_from_realsense,
    open_realsense_cameras,
)

W, H = 424, 240


class Distortion(enum.Enum):
    brown_conrady = 1
    kannala_brandt4 = 2


class Domain(enum.Enum):
    hardware_clock = 0


def _rs_intrinsics(model=Distortion.brown_conrady):
    return SimpleNamespace(
        width=W,
        height=H,
        fx=308.1,
        fy=308.4,
        ppx=211.2,
        ppy=121.9,
        model=model,
        coeffs=[0.01, -0.02, 0.0, 0.0, 0.003],
    )


def test_frame_conversion_keeps_arrays_and_converts_metadata() -> None:
    """Synthetic rgb8/z16 arrays become an RGBDFrame with intrinsics, scale, and the timestamp in s."""
    rng = np.random.default_rng(0)
    color = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    depth = rng.integers(0, 65535, (H, W), dtype=np.uint16)
    intr = intrinsics_from_realsense(_rs_intrinsics())
    assert intr.model == "brown_conrady" and intr.coeffs[4] == 0.003
    frame = frame_from_arrays(color, depth, intr, 1e-4, "123", 42, 1500.0, Domain.hardware_clock)
    assert np.array_equal(frame.color, color) and np.array_equal(frame.depth, depth)
    assert (frame.frame_number, frame.timestamp, frame.timestamp_domain) == (
        42,
        1.5,
        "hardware_clock",
    )
    assert frame.depth_m()[0, 0] == pytest.approx(depth[0, 0] * 1e-4)


def test_frame_conversion_rejects_misaligned_depth() -> None:
    """Depth of another size than colour (not aligned) is refused with a CameraError."""
    intr = intrinsics_from_realsense(_rs_intrinsics())
    with pytest.raises(CameraError, match="aligned to colour"):
        frame_from_arrays(
            np.zeros((H, W, 3), np.uint8),
            np.zeros((480, 640), np.uint16),
            intr,
            1e-4,
            "1",
            0,
            0.0,
            "system_time",
        )


def test_unsupported_distortion_model_is_refused() -> None:
    """A distortion model softik does not implement gets a CameraError naming it."""
    with pytest.raises(CameraError, match="kannala_brandt4"):
        intrinsics_from_realsense(_rs_intrinsics(Distortion.kannala_brandt4))


class FakeRealSense:
    """Just enough of pyrealsense2 to start pipelines and deliver framesets; logs every call."""

    class camera_info(enum.Enum):
        serial_number = 0

    class option(enum.Enum):
        inter_cam_sync_mode = 0

    class stream(enum.Enum):
        depth = 0
        color = 1

    class format(enum.Enum):
        z16 = 0
        rgb8 = 1

    def __init__(self, serials):
        self.log: list[tuple] = []
        self.serials = serials
        rs = self

        class Sensor:
            def __init__(self, serial):
                self.serial = serial

            def supports(self, opt):
                return True

            def set_option(self, opt, value):
                rs.log.append(("sync", self.serial, value))

            def get_depth_scale(self):
                return 1e-4

        class Device:
            def __init__(self, serial):
                self.serial = serial

            def get_info(self, what):
                return self.serial

            def first_depth_sensor(self):
                return Sensor(self.serial)

        class Frame:
            def __init__(self, data):
                self.data = data

            def __bool__(self):
                return True

            def get_data(self):
                return self.data

            def get_frame_number(self):
                return 7

            def get_timestamp(self):
                return 2000.0

            def get_frame_timestamp_domain(self):
                return Domain.hardware_clock

        class Frames:
            def get_color_frame(self):
                return Frame(np.full((H, W, 3), 9, np.uint8))

            def get_depth_frame(self):
                return Frame(np.full((H, W), 3000, np.uint16))

        class Config:
            def enable_device(self, serial):
                self.serial = serial

            def enable_stream(self, *args):
                rs.log.append(("stream",) + args)

        class Pipeline:
            def __init__(self, ctx):
                pass

            def start(self, config):
                rs.log.append(("start", config.serial))
                profile = SimpleNamespace(
                    as_video_stream_profile=lambda: SimpleNamespace(get_intrinsics=_rs_intrinsics)
                )
                return SimpleNamespace(
                    get_device=lambda: Device(config.serial), get_stream=lambda s: profile
                )

            def wait_for_frames(self, timeout_ms):
                return Frames()

            def stop(self):
                rs.log.append(("stop",))

        self.context = lambda: SimpleNamespace(
            query_devices=lambda: [Device(s) for s in self.serials]
        )
        self.config, self.pipeline = Config, Pipeline
        self.align = lambda to: SimpleNamespace(process=lambda frames: frames)


def test_two_cameras_get_sync_modes_before_start_and_capture_aligned_frames() -> None:
    """Master then slave sync mode is set before each pipeline starts; capture gives aligned frames."""
    rs = FakeRealSense(["222", "111"])
    table = {"width": W, "height": H, "fps": 30, "realsense": {"serials": [], "sync": True}}
    cams = open_realsense_cameras(table, 2, rs=rs)
    assert [c.serial for c in cams] == ["111", "222"]  # sorted by serial
    events = [e for e in rs.log if e[0] in ("sync", "start")]
    assert events == [
        ("sync", "111", 1.0),
        ("start", "111"),
        ("sync", "222", 2.0),
        ("start", "222"),
    ]
    assert ("stream", FakeRealSense.stream.color, W, H, FakeRealSense.format.rgb8, 30) in rs.log
    frame = cams[0].capture()
    assert frame.depth_scale == 1e-4 and frame.depth_m()[0, 0] == pytest.approx(0.3)
    assert (frame.serial, frame.timestamp, frame.timestamp_domain) == ("111", 2.0, "hardware_clock")


def test_missing_serial_lists_connected_devices() -> None:
    """Asking for a serial that is not connected names the connected ones."""
    rs = FakeRealSense(["111"])
    table = {"width": W, "height": H, "fps": 30, "realsense": {"serials": ["999"]}}
    with pytest.raises(
        CameraError, match=r"no RealSense camera with serial 999; connected: \['111'\]"
    ):
        open_realsense_cameras(table, 1, rs=rs)
