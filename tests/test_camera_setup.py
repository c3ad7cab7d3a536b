"""Camera configuration from params.toml: defaults, and clear errors for bad settings."""

from __future__ import annotations

import copy

import pytest

from pipeline.cameras.camera import Camera
from pipeline.config import load_params
from pipeline.config.cameras import load_reference_markers
from pipeline.config.params import Params
from pipeline.errors import CameraError, ConfigError
from pipeline.rig.camera_setup import load_cameras


@pytest.fixture()
def params(params_file):
    return copy.deepcopy(load_params(params_file))


def test_default_configuration_gives_two_registrable_cameras(params) -> None:
    """The default params give 2 cameras, each seeing at least the required reference markers."""
    cams = load_cameras(Params.of(params).cameras)
    assert len(cams) == 2 and all(isinstance(c, Camera) for c in cams)
    refs = load_reference_markers(params)
    for cam in cams:
        assert len(cam.visible_marker_ids(refs)) >= params["cameras"]["min_reference_markers"]
    frame = cams[0].capture()
    assert (
        frame.color.shape == (480, 640, 3)
        and frame.depth_scale == 1e-4
        and frame.timestamp_domain == "simulation"
    )


def test_camera_seeing_no_reference_marker_is_refused(params) -> None:
    """A camera aimed where no reference marker is gets a ConfigError naming it and the fix."""
    params["cameras"]["poses"][0]["look_at"] = [
        -0.04,
        -0.14,
        0.0,
    ]  # straight down at the bare floor
    params["cameras"]["poses"][0]["up"] = [0.0, 1.0, 0.0]
    with pytest.raises(ConfigError, match=r"virtual-0.*sees 0 reference marker.*aim it"):
        load_cameras(Params.of(params).cameras)


def test_resolution_realsense_does_not_offer_is_refused(params) -> None:
    """641x480 is refused, with the list of RealSense resolutions."""
    params["cameras"]["width"] = 641
    with pytest.raises(
        ConfigError, match=r"641x480 is not a RealSense stream; use one of .*640x480"
    ):
        load_cameras(Params.of(params).cameras)


@pytest.mark.parametrize(
    ("path", "value", "message"),
    [
        (("count",), 5, "count must be 1 to 4"),
        (("fps",), 25, "not a RealSense frame rate"),
        (("backend",), "kinect", "backend must be"),
        (("noise", "depth_sigma"), 0.1, "unknown keys"),
        (("noise", "flying"), 2.0, "probability"),
        (("distortion",), "fisheye", "distortion model"),
    ],
)
def test_bad_setting_gets_clear_error(params, path, value, message) -> None:
    """Each malformed [cameras] setting gets a ConfigError saying what is wrong."""
    table = params["cameras"]
    for key in path[:-1]:
        table = table[key]
    table[path[-1]] = value
    with pytest.raises(ConfigError, match=message):
        load_cameras(Params.of(params).cameras)


def test_camera_outside_cube_is_refused(params) -> None:
    """A camera placed outside the cube is refused."""
    params["cameras"]["poses"][1]["position"] = [0.05, -0.5, 0.25]
    with pytest.raises(ConfigError, match="inside the cube"):
        load_cameras(Params.of(params).cameras)


def test_realsense_backend_without_pyrealsense2_names_install_command(params, monkeypatch) -> None:
    """Choosing the RealSense backend without pyrealsense2 says how to install it."""
    monkeypatch.setitem(__import__("sys").modules, "pyrealsense2", None)
    params["cameras"]["backend"] = "realsense"
    with pytest.raises(CameraError, match=r"pip install 'softik\[realsense\]'"):
        load_cameras(Params.of(params).cameras)


def test_clock_stamps_virtual_frames(params) -> None:
    """Frames carry the given clock's time and increasing frame numbers; by default frame / fps."""
    times = iter([1.25, 1.5])
    cam = load_cameras(
        Params.of(params).replace("cameras", count=1).cameras, clock=lambda: next(times)
    )[0]
    a, b = cam.capture(), cam.capture()
    assert (a.timestamp, b.timestamp, a.frame_number, b.frame_number) == (1.25, 1.5, 0, 1)
    plain = load_cameras(Params.of(params).replace("cameras", count=1).cameras)[0]
    plain.seek(30)
    assert plain.capture().timestamp == 30 / params["cameras"]["fps"]
