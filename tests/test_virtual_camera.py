"""Virtual cameras against ground truth: detection, corner accuracy, depth, occlusion, noise."""

from __future__ import annotations

import copy

import cv2
import numpy as np
import pytest
from finger_states import arc_state

from pipeline.cameras.camera import Intrinsics
from pipeline.cameras.marker import MarkerPose
from pipeline.config import load_params
from pipeline.config.params import Params
from pipeline.rig.camera_setup import load_cameras, show_finger
from pipeline.rig.noise import NoiseModel
from pipeline.rig.scene import CubeGeometry, Scene, aruco_detector
from pipeline.rig.virtual_camera import CameraPose, VirtualCamera, VirtualCameraConfig

CURVATURES = (-20.0, 0.0, 12.0)


@pytest.fixture(scope="module")
def exact_params(params_file):
    p = copy.deepcopy(load_params(params_file))
    p["cameras"]["noise"]["enabled"] = False
    return p


@pytest.fixture(scope="module")
def exact_cameras(exact_params):
    return load_cameras(Params.of(exact_params).cameras)


def _detect(frame) -> dict[int, np.ndarray]:
    corners, ids, _ = aruco_detector().detectMarkers(cv2.cvtColor(frame.color, cv2.COLOR_RGB2GRAY))
    return {} if ids is None else {int(i): c[0] for i, c in zip(ids.ravel(), corners, strict=True)}


@pytest.mark.parametrize("curvature", CURVATURES)
def test_noise_off_detects_visible_markers_within_half_pixel(
    exact_cameras, curvature: float
) -> None:
    """Every marker that should be visible is detected, its corners within 0.5 px of the truth."""
    state = arc_state(curvature)
    show_finger(exact_cameras, state)
    for cam in exact_cameras:
        markers = {m.id: m for m in state.markers + cam.scene.reference_markers}
        visible = cam.visible_marker_ids(markers.values())
        assert set(m.id for m in state.markers) & set(visible), (
            f"{cam.serial} sees no finger marker"
        )
        found = _detect(cam.capture())
        assert set(visible) <= set(found), (
            f"{cam.serial}: missed {sorted(set(visible) - set(found))}"
        )
        for i in visible:
            err = np.abs(found[i] - cam.project_truth(markers[i].corners())).max()
            assert err < 0.5, f"{cam.serial} marker {i}: corner error {err:.2f} px"


def test_noise_off_corners_with_lens_distortion(exact_params) -> None:
    """With Brown-Conrady distortion the detected corners still match the distorted truth."""
    p = copy.deepcopy(exact_params)
    p["cameras"]["distortion"] = "brown_conrady"
    p["cameras"]["coeffs"] = [0.06, -0.12, 0.0008, -0.0006, 0.03]
    cam = load_cameras(Params.of(p).replace("cameras", count=1).cameras)[0]
    state = arc_state(8.0)
    show_finger([cam], state)
    markers = {m.id: m for m in state.markers + cam.scene.reference_markers}
    visible = cam.visible_marker_ids(markers.values())
    found = _detect(cam.capture())
    assert visible and set(visible) <= set(found)
    errs = [np.abs(found[i] - cam.project_truth(markers[i].corners())).max() for i in visible]
    assert max(errs) < 0.5


def test_noise_off_depth_at_marker_centre_deprojects_to_truth(exact_cameras) -> None:
    """The depth at a marker's centre pixel deprojects to its true centre within 0.5 mm."""
    state = arc_state(10.0)
    show_finger(exact_cameras, state)
    for cam in exact_cameras:
        frame = cam.capture()
        markers = {m.id: m for m in state.markers + cam.scene.reference_markers}
        for i in cam.visible_marker_ids(markers.values()):
            uv = cam.project_truth(markers[i].center[None])[0]
            u, v = np.rint(uv).astype(int)
            z = frame.depth[v, u] * frame.depth_scale
            p_cam = frame.intrinsics.deproject(uv, z)
            p_cube = cam.pose.rotation @ p_cam + cam.pose.position
            err = np.linalg.norm(p_cube - markers[i].center)
            assert err < 5e-4, f"{cam.serial} marker {i}: {err * 1e3:.2f} mm"


def _camera(
    scene: Scene, position, look_at, noise: NoiseModel | None = None, seed: int = 0
) -> VirtualCamera:
    intr = Intrinsics(640, 480, 615.0, 615.0, 319.5, 239.5)
    config = VirtualCameraConfig("test", intr, CameraPose.look_at(position, look_at))
    return VirtualCamera(config, scene, noise or NoiseModel(enabled=False), seed=seed)


def test_marker_facing_away_is_not_detected() -> None:
    """A camera behind the finger sees none of its markers (they face the other way)."""
    scene = Scene()
    state = arc_state(0.0)
    scene.set_finger_state(state)
    front = _camera(scene, [0.0, -0.14, 0.25], [0.0, 0.0, 0.25])
    back = _camera(scene, [0.0, 0.14, 0.25], [0.0, 0.0, 0.25])
    assert set(_detect(front.capture())) == {m.id for m in state.markers}
    assert not set(_detect(back.capture())) & {m.id for m in state.markers}
    assert back.visible_marker_ids(state.markers) == []


def test_marker_hidden_behind_finger_is_not_detected() -> None:
    """A wall marker straight behind the finger is found only once the finger is gone."""
    hidden = MarkerPose(30, [0.0, 0.15, 0.24], [0.0, -1.0, 0.0], [1.0, 0.0, 0.0], 0.02)
    scene = Scene(reference_markers=(hidden,))
    cam = _camera(scene, [0.0, -0.14, 0.24], [0.0, 0.0, 0.24])
    scene.set_finger_state(arc_state(0.0))
    assert 30 not in _detect(cam.capture())
    assert 30 not in cam.visible_marker_ids(scene.reference_markers)
    scene.set_finger_state(None)
    assert 30 in _detect(cam.capture())


@pytest.mark.parametrize("distance", [0.25, 0.5])
def test_depth_noise_sigma_follows_z_squared(distance: float) -> None:
    """The measured depth noise on a flat wall is within 20 % of k z^2."""
    scene = Scene(cube=CubeGeometry((0.4, 1.2, 0.3)))
    noise = NoiseModel(invalid_random=0.01)
    wall_y = scene.cube.upper[1]
    cam = _camera(scene, [0.0, wall_y - distance, 0.15], [0.0, wall_y, 0.15], noise=noise, seed=3)
    exact = cam.render_exact()[1][200:280, 280:360]
    depth = np.stack([cam.capture().depth_m()[200:280, 280:360] for _ in range(3)])
    err = depth - exact
    valid = np.isfinite(err)
    assert 0.95 < valid.mean() < 1.0  # the random dropouts are there, and only they
    sigma = np.std(err[valid])
    assert sigma == pytest.approx(noise.depth_sigma(distance), rel=0.2)


def test_frames_are_deterministic_for_a_seed(params_file) -> None:
    """The same seed gives identical frames (also after seek); another seed gives other noise."""
    p = load_params(params_file)
    state = arc_state(5.0)
    a, b, c = (
        load_cameras(Params.of(p).replace("cameras", count=1).cameras, seed=7),
        load_cameras(Params.of(p).replace("cameras", count=1).cameras, seed=7),
        load_cameras(Params.of(p).replace("cameras", count=1).cameras, seed=8),
    )
    for cams in (a, b, c):
        show_finger(cams, state)
    fa, fb, fc = a[0].capture(), b[0].capture(), c[0].capture()
    assert np.array_equal(fa.color, fb.color) and np.array_equal(fa.depth, fb.depth)
    assert not np.array_equal(fa.color, fc.color) and not np.array_equal(fa.depth, fc.depth)
    second = a[0].capture()
    assert second.frame_number == 1 and not np.array_equal(second.depth, fa.depth)
    b[0].seek(1)
    assert np.array_equal(b[0].capture().depth, second.depth)


def test_every_finger_marker_is_seen_over_the_motor_range(exact_params) -> None:
    """Over a grid of the motor range, every finger marker is visible and detected in some camera."""
    from pipeline.rig.finger import load_finger

    finger = load_finger(Params.of(exact_params).rig)
    cams = load_cameras(Params.of(exact_params).cameras)
    lo, hi = exact_params["rig"]["motors"]["min_steps"], exact_params["rig"]["motors"]["max_steps"]
    grid = [np.rint(np.linspace(a, b, 4)).astype(int) for a, b in zip(lo, hi, strict=True)]
    for a0 in grid[0]:
        for a1 in grid[1]:
            state = finger.solve([a0, a1])
            show_finger(cams, state)
            seen: set[int] = set()
            for cam in cams:
                found = _detect(cam.capture())
                visible = cam.visible_marker_ids(state.markers)
                assert set(visible) <= set(found), (
                    f"alpha {a0, a1}, {cam.serial}: missed {set(visible) - set(found)}"
                )
                for i in visible:
                    err = np.abs(found[i] - cam.project_truth(state.marker(i).corners())).max()
                    assert err < 0.5, (
                        f"alpha {a0, a1}, {cam.serial} marker {i}: corner error {err:.2f} px"
                    )
                seen |= set(visible)
            assert seen == {m.id for m in state.markers}, (
                f"alpha {a0, a1}: markers {set(m.id for m in state.markers) - seen} unseen"
            )
