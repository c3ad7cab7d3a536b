"""The RealSense backend through Intel's SDK: virtual-camera frames recorded by a software
device, played back by the backend, come out as they went in."""

from __future__ import annotations

import copy
import ctypes.util
import enum
import json
import math
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from realsense_files import virtual_frames, write_recording

from pipeline.cameras.camera import Intrinsics
from pipeline.cameras.realsense import (
    RealSenseConfig,
    import_pyrealsense2,
    intrinsics_from_realsense,
    open_realsense_cameras,
)
from pipeline.cli import run
from pipeline.config import load_params
from pipeline.config.params import Params
from pipeline.errors import CameraError, ConfigError
from pipeline.rig.camera_setup import load_cameras
from tests.conftest import REPO

W, H = 64, 48  # rs.align and rs.recorder take any size; small keeps the tests fast
COLOUR = Intrinsics(W, H, 57.5, 57.25, 31.75, 23.25)
DEPTH = Intrinsics(W, H, 55.0, 55.0, 32.25, 24.25)  # wider than colour, as on a D400


def _params(params_file, files, count=None):
    """The default parameters with the RealSense backend playing ``files``."""
    p = copy.deepcopy(load_params(params_file))
    p["cameras"]["backend"] = "realsense"
    p["cameras"]["realsense"]["playback"] = [str(f) for f in files]
    p["cameras"]["realsense"]["timeout"] = 5.0  # the end of a recording is a timeout
    if count is None:
        p["cameras"].pop("count")
    else:
        p["cameras"]["count"] = count
    return p


def _play(cam, n: int) -> list:
    """The frames ``cam`` returns until frame ``n - 1`` or the end of its recording."""
    frames = []
    while not frames or frames[-1].frame_number < n - 1:
        try:
            frames.append(cam.capture())
        except CameraError as e:
            assert "the end of the recording?" in str(e)
            break
    return frames


def _replay(params, n: int, tries: int = 3) -> tuple[list, list]:
    """The cameras of ``params`` and the frames each plays, opened again (up to ``tries``
    times) when a playback delivers no frame at all, which the SDK rarely does on a loaded
    machine (docs/rig.md)."""
    for _ in range(tries):
        cams = load_cameras(Params.of(params).cameras)
        try:
            played = [_play(c, n) for c in cams]
        finally:
            for c in cams:
                c.close()
        if all(played):
            break
    return cams, played


def _assert_played(out, sent, serial, domain) -> None:
    """Each frame played back is the recorded frame of its number, in order.

    The frames' colours differ, so the pixels tell which frame was played. The pipeline may
    skip a frameset when the test process falls behind the playback (docs/rig.md), but frames
    come back, in order, and nothing comes back that was not recorded.
    """
    numbers = [f.frame_number for f in out]
    assert numbers and numbers == sorted(set(numbers)) and set(numbers) <= set(range(len(sent)))
    for f in out:
        s = sent[f.frame_number]
        assert f.intrinsics == s.intrinsics and f.depth_scale == s.depth_scale
        assert f.serial == serial and f.timestamp_domain == domain
        assert f.timestamp == pytest.approx(s.timestamp, abs=1e-9)  # the file keeps ns
        assert np.array_equal(f.color, s.color)
        valid = f.depth > 0
        assert valid.mean() > 0.9 and np.array_equal(f.depth[valid], s.depth[valid])


def test_a_recording_plays_back_as_the_frames_that_went_in(tmp_path, params_file) -> None:
    """Intrinsics, depth scale, colour, frame numbers, timestamps with domain and depth come back."""
    sent = virtual_frames(COLOUR, 4)
    assert not np.array_equal(sent[0].color, sent[1].color)
    path = write_recording(tmp_path / "cam0.db3", sent, serial="823112060111")
    (cam,), (played,) = _replay(_params(params_file, [path]), len(sent))
    assert cam.serial == "823112060111" and cam.playback == path
    assert cam.intrinsics == COLOUR and cam.depth_scale == 1e-4
    _assert_played(played, sent, "823112060111", "hardware_clock")


def test_two_recordings_are_two_cameras_in_file_order(tmp_path, params_file) -> None:
    """Each file is one camera, in the order listed, each with its own serial and clock domain."""
    small = Intrinsics(80, 60, 70.0, 70.0, 39.5, 29.5)  # another size and lens
    sent = [
        virtual_frames(COLOUR, 3, start=3.0),
        virtual_frames(small, 3, depth_scale=2.5e-4, start=7.25),
    ]
    files = [
        write_recording(tmp_path / "a.db3", sent[0], serial="222", domain="global_time"),
        write_recording(tmp_path / "b.db3", sent[1], serial="111", domain="system_time"),
    ]
    cams, played = _replay(_params(params_file, files, count=2), 3)
    assert [c.serial for c in cams] == ["222", "111"]
    for cam, out, frames, domain in zip(
        cams, played, sent, ("global_time", "system_time"), strict=True
    ):
        _assert_played(out, frames, cam.serial, domain)


def _align_reference(depth, depth_intr, colour_intr, rotation, translation, scale):
    """Depth aligned to colour the way rs.align does it, with softik's own (de)projection.

    Each depth pixel's corners (u -/+ 0.5, v -/+ 0.5) are deprojected at its depth, moved into
    the colour frame and projected; the colour pixels from int(corner + 0.5) of one to that of
    the other get the depth pixel's value, the smallest where several land
    (``align_images`` in librealsense's ``src/proc/align.cpp``), clipped to the image pixel
    by pixel (``move_depth_to_other`` in ``src/proc/sse/sse-align.cpp``).

    Returns:
        The aligned depth, shape (H, W), and the pixels a corner within 1e-3 px of a rounding
        boundary could reach, where float32 (the SDK) and float64 (here) may round apart.
    """
    out = np.zeros((colour_intr.height, colour_intr.width), np.int64)
    undecided = np.zeros(out.shape, bool)
    ys, xs = np.nonzero(depth)
    z = depth[ys, xs] * scale
    corners, near = [], np.zeros(len(xs), bool)
    for off in (-0.5, 0.5):
        points = depth_intr.deproject(np.stack([xs + off, ys + off], -1), z)  # (N, 3)
        uv = colour_intr.project(points @ rotation.T + translation) + 0.5  # (N, 2)
        near |= (np.abs(uv - np.rint(uv)) < 1e-3).any(-1)
        corners.append(np.trunc(uv).astype(int))
    (x0, y0), (x1, y1) = corners[0].T, corners[1].T
    for k in range(len(xs)):
        rows = slice(max(y0[k], 0), max(y1[k] + 1, 0))
        cols = slice(max(x0[k], 0), max(x1[k] + 1, 0))
        block, value = out[rows, cols], depth[ys[k], xs[k]]
        block[:] = np.where(block > 0, np.minimum(block, value), value)
        if near[k]:
            undecided[max(y0[k] - 1, 0) : y1[k] + 2, max(x0[k] - 1, 0) : x1[k] + 2] = True
    return out, undecided


def test_aligned_depth_follows_the_depth_to_colour_extrinsics(tmp_path, params_file) -> None:
    """With a rotated, shifted depth sensor, aligned depth matches the backend's own reprojection."""
    a = math.radians(2.0)
    rotation = np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])
    translation = np.array([0.015, 0.002, -0.001])  # [m]
    colour = Intrinsics(
        W, H, 57.5, 57.25, 31.8, 23.1, "modified_brown_conrady", (0.05, -0.02, 0, 0, 0.003)
    )
    sent = virtual_frames(colour, 1)
    depth = virtual_frames(DEPTH, 1)[0].depth  # what a depth sensor at the colour camera would see
    path = write_recording(
        tmp_path / "cam0.db3",
        sent,
        serial="1",
        depth=[depth],
        depth_intrinsics=DEPTH,
        extrinsics=(rotation, translation),
    )
    (cam,) = load_cameras(Params.of(_params(params_file, [path])).cameras)
    try:
        out = cam.capture()
    finally:
        cam.close()
    want, undecided = _align_reference(depth, DEPTH, colour, rotation, translation, 1e-4)
    assert out.intrinsics == colour and np.array_equal(out.color, sent[0].color)
    assert (~undecided).mean() > 0.85
    assert np.array_equal(out.depth[~undecided], want[~undecided])
    assert not np.array_equal(out.depth, depth)  # the extrinsics moved it


def test_count_that_disagrees_with_the_playback_files_is_refused(tmp_path, params_file) -> None:
    """[cameras] count = 2 with one playback file is one ConfigError naming both."""
    path = write_recording(tmp_path / "cam0.db3", virtual_frames(COLOUR, 1), serial="1")
    with pytest.raises(ConfigError, match=r"count = 2 but .*playback lists 1 file"):
        load_cameras(Params.of(_params(params_file, [path], count=2)).cameras)


@pytest.mark.parametrize(
    ("case", "message"),
    [
        ("missing", r"nope\.db3 does not exist; give the path"),
        ("text", r"not\.db3 is not a RealSense recording .*realsense-viewer"),
        ("bag", r"x\.bag is not a RealSense recording"),
        ("depth", r"colour\.db3 holds no depth stream in z16"),
        ("color", r"depth\.db3 holds no color stream in rgb8"),
    ],
)
def test_bad_playback_file_is_named_with_the_fix(tmp_path, params_file, case, message) -> None:
    """A missing file, another kind of file, or one without depth or colour: one line naming it."""
    frames = virtual_frames(COLOUR, 1)
    path = {
        "missing": tmp_path / "nope.db3",
        "text": tmp_path / "not.db3",
        "bag": tmp_path / "x.bag",
        "depth": tmp_path / "colour.db3",
        "color": tmp_path / "depth.db3",
    }[case]
    if case in ("text", "bag"):
        path.write_text("hello\n")
    elif case in ("depth", "color"):
        write_recording(
            path, frames, serial="1", streams=({"depth": "color", "color": "depth"}[case],)
        )
    with pytest.raises(CameraError, match=message) as info:
        load_cameras(Params.of(_params(params_file, [path])).cameras)
    assert "\n" not in str(info.value) and str(path) in str(info.value)


def test_serials_and_playback_together_are_refused(params_file) -> None:
    """Devices and recordings at once is a ConfigError, not a silent choice."""
    p = _params(params_file, ["a.db3"])
    p["cameras"]["realsense"]["serials"] = ["123"]
    with pytest.raises(ConfigError, match="serials .* or playback .*, not both"):
        load_cameras(Params.of(p).cameras)


def _realsense_params_file(params_file, tmp_path, files) -> str:
    """A params file whose cameras are RealSense recordings ``files``."""
    text = params_file.read_text()
    text = text.replace(
        'backend = "virtual"\n# Number of cameras', 'backend = "realsense"\n# Number of cameras', 1
    )
    text = text.replace("count = 2\n", f"count = {len(files)}\n", 1)
    text = text.replace("playback = []\n", f"playback = {json.dumps([str(f) for f in files])}\n", 1)
    path = tmp_path / "params.toml"
    path.write_text(text)
    return str(path)


def test_record_refuses_playback_cameras(tmp_path, params_file, capsys) -> None:
    """softik record with playback cameras exits 1 with one line, writing nothing."""
    path = write_recording(tmp_path / "cam0.db3", virtual_frames(COLOUR, 1), serial="1")
    params = _realsense_params_file(params_file, tmp_path, [path])
    out = tmp_path / "rec.mcap"
    assert run(["--params", params, "record", "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "playback cannot be recorded" in err[0]
    assert not out.exists()


def test_snapshot_of_recordings_writes_the_frames(tmp_path, params_file) -> None:
    """softik rig snapshot with RealSense recordings (no --alpha) writes a recorded frame per camera."""
    sent = [virtual_frames(COLOUR, 2), virtual_frames(COLOUR, 2, depth_scale=5e-4, start=1.0)]
    files = [
        write_recording(tmp_path / f"cam{i}.db3", s, serial=f"s{i}") for i, s in enumerate(sent)
    ]
    params = _realsense_params_file(params_file, tmp_path, files)
    out = tmp_path / "snap"
    assert run(["--params", params, "rig", "snapshot", "--out", str(out)]) == 0
    import cv2

    for i, frames in enumerate(sent):
        meta = json.loads((out / f"cam{i}_intrinsics.json").read_text())
        assert meta["serial"] == f"s{i}" and meta["depth_scale"] == frames[0].depth_scale
        assert Intrinsics.from_dict(meta["intrinsics"]) == COLOUR
        colour = cv2.cvtColor(cv2.imread(str(out / f"cam{i}_color.png")), cv2.COLOR_BGR2RGB)
        assert np.array_equal(colour, frames[meta["frame_number"]].color)
        depth = cv2.imread(str(out / f"cam{i}_depth.png"), cv2.IMREAD_UNCHANGED)
        assert depth.dtype == np.uint16 and depth.shape == (H, W)
        assert (out / f"cam{i}_depth_color.png").is_file()


def test_snapshot_alpha_is_for_the_virtual_cameras_only(tmp_path, params_file, capsys) -> None:
    """--alpha with real cameras, or none with virtual ones, is one error line."""
    path = write_recording(tmp_path / "cam0.db3", virtual_frames(COLOUR, 1), serial="1")
    params = _realsense_params_file(params_file, tmp_path, [path])
    assert (
        run(["--params", params, "rig", "snapshot", "--alpha", "0,0", "--out", str(tmp_path / "a")])
        == 1
    )
    assert "leave --alpha out" in capsys.readouterr().err
    assert run(["--params", str(params_file), "rig", "snapshot", "--out", str(tmp_path / "b")]) == 1
    assert "need --alpha" in capsys.readouterr().err


def test_pyrealsense2_loads_libusb_from_its_wheel_or_says_what_to_install() -> None:
    """Without a system libusb, the libusb-package library is loaded; without either, one line says what to install."""
    code = (
        "import sys; sys.modules['libusb_package'] = None\n"
        "from pipeline.cameras.realsense import import_pyrealsense2\n"
        "from pipeline.errors import CameraError\n"
        "try: import_pyrealsense2(); print('loaded')\n"
        "except CameraError as e: print(e)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True
    )
    if ctypes.util.find_library("usb-1.0") is None:
        assert out.stdout.strip().splitlines() == [
            "pyrealsense2 needs libusb-1.0, which this system lacks; run: pip install libusb-package "
            "(or apt-get install libusb-1.0-0)"
        ]
    else:
        assert out.stdout.strip() == "loaded"
    assert import_pyrealsense2().__name__ == "pyrealsense2"  # with libusb-package installed


def test_unsupported_distortion_model_is_refused() -> None:
    """A distortion model softik does not implement gets a CameraError naming it."""
    rs = import_pyrealsense2()
    intr = rs.intrinsics()
    intr.width, intr.height, intr.fx, intr.fy = W, H, 50.0, 50.0
    intr.model = rs.distortion.kannala_brandt4
    with pytest.raises(CameraError, match="kannala_brandt4"):
        intrinsics_from_realsense(intr)


class FakeRealSense:
    """Just enough of pyrealsense2 to find live devices and start them; logs every call.

    The SDK's software device has no hardware-sync option to set before a pipeline starts, so
    the start-up order of live devices is checked on this stand-in.
    """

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
                intr = SimpleNamespace(
                    width=W,
                    height=H,
                    fx=50.0,
                    fy=50.0,
                    ppx=31.5,
                    ppy=23.5,
                    model="none",
                    coeffs=[0.0] * 5,
                )
                profile = SimpleNamespace(
                    as_video_stream_profile=lambda: SimpleNamespace(
                        get_intrinsics=lambda: intr, fps=lambda: 30
                    )
                )
                return SimpleNamespace(
                    get_device=lambda: Device(config.serial), get_stream=lambda s: profile
                )

            def stop(self):
                rs.log.append(("stop",))

        self.context = lambda: SimpleNamespace(
            query_devices=lambda: [Device(s) for s in self.serials]
        )
        self.config, self.pipeline = Config, Pipeline
        self.align = lambda to: None


def test_two_live_cameras_get_sync_modes_before_their_pipelines_start() -> None:
    """Master then slave sync mode is set before each pipeline starts, devices sorted by serial."""
    rs = FakeRealSense(["222", "111"])
    config = RealSenseConfig(serials=[], sync=True)
    cams = open_realsense_cameras(config, (W, H), 30, 2, rs=rs)
    assert [c.serial for c in cams] == ["111", "222"]
    events = [e for e in rs.log if e[0] in ("sync", "start")]
    assert events == [
        ("sync", "111", 1.0),
        ("start", "111"),
        ("sync", "222", 2.0),
        ("start", "222"),
    ]
    assert ("stream", FakeRealSense.stream.color, W, H, FakeRealSense.format.rgb8, 30) in rs.log


def test_missing_serial_lists_connected_devices() -> None:
    """Asking for a serial that is not connected names the connected ones."""
    rs = FakeRealSense(["111"])
    config = RealSenseConfig(serials=["999"])
    with pytest.raises(
        CameraError, match=r"no RealSense camera with serial 999; connected: \['111'\]"
    ):
        open_realsense_cameras(config, (W, H), 30, 1, rs=rs)
