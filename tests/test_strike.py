"""The ball task: the rendered ball, its detection, camera registration and strike episodes."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from evaluate_problems import small_rig
from mcap.reader import make_reader

from pipeline.cli import run
from pipeline.config import load_params
from pipeline.config.params import Params
from pipeline.demo.ball import BallLook, detect_ball
from pipeline.demo.cameras import register_cameras
from pipeline.demo.strike import run_strikes
from pipeline.errors import BundleError, CameraError, ConfigError
from pipeline.rig.camera_setup import load_cameras, show_finger
from pipeline.rig.scene import Ball


@pytest.fixture(scope="module")
def rig():
    return small_rig()


@pytest.fixture(scope="module")
def view(rig):
    """Two virtual cameras watching the finger at rest, and their poses from the reference markers."""
    params = load_params(rig.params)
    cameras = load_cameras(Params.of(params).cameras)
    show_finger(cameras, rig.finger.solve([0, 0]))
    frames = [c.capture() for c in cameras]
    poses = register_cameras([[f] for f in frames], Params.of(params))
    yield cameras, poses
    cameras[0].scene.set_ball(None)


def test_registration_finds_the_camera_poses(view):
    """Each camera's position from the reference markers is within 1 mm of the truth."""
    cameras, poses = view
    for cam, pose in zip(cameras, poses, strict=True):
        assert np.linalg.norm(pose.position - cam.pose.position) < 1e-3
        assert pose.reprojection_rms_px < 0.5 and len(pose.marker_ids) >= 3


def test_ball_depth_matches_the_sphere(view):
    """The depth rendered through the ball's centre is where that ray meets the sphere."""
    cameras, _ = view
    cam, center, r = cameras[0], np.array([0.03, -0.03, 0.22]), 0.01
    cam.scene.set_ball(Ball(center, r))
    _, depth, _ = cam.render_exact()
    c = cam.pose.to_camera(center)
    u, v = np.rint(cam.intrinsics.project(c)).astype(int)
    ray = np.append(cam.intrinsics.pixel_rays(np.array([u, v], dtype=float)), 1.0)
    t = ray @ c / (ray @ ray)
    z = t - np.sqrt(
        t * t - (c @ c - r * r) / (ray @ ray)
    )  # nearer root; the ray's z component is 1
    assert abs(depth[v, u] - z) < 5e-5


def test_detector_finds_a_rendered_ball(view):
    """Colour + depth put a noisy rendered ball's centre within 0.5 mm of where it really is."""
    cameras, poses = view
    for center in ([0.04, -0.012, 0.23], [-0.05, -0.01, 0.24]):
        cameras[0].scene.set_ball(Ball(np.array(center), 0.01))
        det = detect_ball([c.capture() for c in cameras], poses, BallLook())
        assert np.linalg.norm(det.center - center) < 5e-4
        assert det.rms_mm < 0.5 and min(det.points) > 100


def test_no_ball_in_view_is_a_clear_error(view):
    """Without a ball (the orange finger is not one), detection raises a CameraError."""
    cameras, poses = view
    cameras[0].scene.set_ball(None)
    with pytest.raises(CameraError, match="no ball found"):
        detect_ball([c.capture() for c in cameras], poses, BallLook())


def test_a_strike_on_a_reachable_ball_hits_and_is_recorded(rig, tmp_path):
    """One strike over the virtual serial board hits, and the MCAP episode holds its story."""
    out = tmp_path / "strike.mcap"
    result = run_strikes(rig.bundle, out, Params.of(load_params(rig.params)), balls=1, seed=1)
    (s,) = result.strikes
    assert s.hit and s.miss_mm <= 5.0 and s.detection_error_mm < 0.5
    # the tip is where the board's positions put it: homing left the counters' 0 this far
    # from the stress-free taut points (within the 5 steps homing promises)
    error = np.array(result.home) - rig.finger.ground_truth.taut_steps()
    assert np.all(np.abs(error) <= 5)
    reached = rig.finger.solve(s.alpha + error).marker(5).center
    np.testing.assert_allclose(reached, s.tip)
    with open(out, "rb") as fh:
        reader = make_reader(fh)
        topics = [c.topic for _, c, _ in reader.iter_messages()]
        strike = [
            json.loads(m.data)
            for _, c, m in make_reader(open(out, "rb")).iter_messages(
                topics=["/softik/demo/strike"]
            )
        ]
    for topic in (
        "/cam0/color/image_raw",
        "/cam1/aligned_depth_to_color/image_raw",
        "/softik/motors/command",
        "/softik/demo/ball",
    ):
        assert topic in topics
    assert strike[0]["hit"] and strike[0]["alpha"] == [int(v) for v in s.alpha]


def test_strike_cli_reports_the_success_rate(rig, tmp_path, capsys):
    """softik demo strike prints each ball and the success rate; bad inputs exit 1 with one line."""
    base = ["--params", str(rig.params), "demo", "strike", "--quiet"]
    assert (
        run([*base, "--bundle", str(rig.bundle), "--out", str(tmp_path / "e.mcap"), "--seed", "2"])
        == 0
    )
    text = capsys.readouterr().out
    assert (
        re.search(r"^[01]/1 hits \((0|100) %, hit = tip within 5 mm", text, re.M)
        and "ball 0:" in text
    )
    assert run([*base, "--bundle", str(tmp_path / "none.npz")]) == 1
    assert "none.npz" in capsys.readouterr().err
    assert run([*base, "--bundle", str(rig.bundle), "--balls", "0"]) == 1
    assert "--balls" in capsys.readouterr().err


def test_strike_refuses_other_robots_and_bad_params(rig, tmp_path):
    """A bundle of another robot, or an unknown [demo.strike] key, is refused before anything moves."""
    from pipeline.config.fit import config_from_params
    from pipeline.export import export_bundle
    from pipeline.models.artifact import fit_file
    from pipeline.table import make_table, read_table, write_table

    table = read_table(rig.table)
    other = make_table(
        table.alpha,
        table.shapes,
        [20 + i for i in table.marker_ids],
        frame="cube",
        motor_limits=table.motor_limits,
    )
    write_table(tmp_path / "o.parquet", other)
    fit_file(tmp_path / "o.parquet", tmp_path / "o.model.npz", config_from_params({}, regions=1))
    export_bundle(tmp_path / "o.model.npz", tmp_path / "o.npz")
    params = load_params(rig.params)
    with pytest.raises(BundleError, match="do not match the virtual robot's markers"):
        run_strikes(tmp_path / "o.npz", tmp_path / "x.mcap", Params.of(params))
    with pytest.raises(ConfigError, match=r"\[demo.strike\] has unknown keys \['size'\]"):
        run_strikes(
            rig.bundle, tmp_path / "x.mcap", Params.of({**params, "demo": {"strike": {"size": 1}}})
        )
    assert not (tmp_path / "x.mcap").exists()


def test_strike_refuses_the_three_tendon_finger_in_one_line(repo_root, tmp_path, capsys):
    """params-three.toml (P = 3): exit 1, one line naming P = 2 and P = 3, nothing written."""
    out = tmp_path / "x.mcap"
    argv = ["--params", str(repo_root / "params-three.toml"), "demo", "strike", "--out", str(out)]
    assert run([*argv, "--bundle", str(tmp_path / "three.npz"), "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "P = 2" in err[0] and "P = 3" in err[0]
    assert not out.exists()
