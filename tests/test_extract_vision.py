"""Marker detection, 3-D centres, fusion and registration on synthetic frames with known answers."""

from __future__ import annotations

import numpy as np
import pytest
from extract_scenes import PlaneMarker, default_lens, facing, render, rot, to_camera, wall_scene

from pipeline.cameras.marker import MarkerPose
from pipeline.extract._edges import refine_quad
from pipeline.extract.detect import DetectConfig, MarkerDetector
from pipeline.extract.fusion import FusionConfig, fuse_points
from pipeline.extract.markers3d import Marker3DConfig, observe_markers
from pipeline.extract.registration import (
    ReferenceViews,
    RegistrationConfig,
    kabsch,
    register_camera,
)

DIST = (0.06, -0.08, 0.0008, -0.0005, 0.02)

FINGER = [
    PlaneMarker(0, np.array([0.0, 0.0, 0.30]), facing(), 0.008),
    PlaneMarker(3, np.array([0.05, 0.03, 0.33]), facing(30, 10), 0.008),
    PlaneMarker(5, np.array([-0.08, -0.05, 0.28]), facing(-15, 20), 0.008),
    PlaneMarker(12, np.array([0.12, -0.1, 0.42]), facing(10, -30), 0.03),
]


@pytest.fixture(scope="module", params=[(), DIST], ids=["pinhole", "distorted"])
def scene(request):
    """A frame of four markers, with and without lens distortion."""
    lens = default_lens(request.param)
    color, depth = render(lens, FINGER, noise_m=0.0005, seed=3)
    return lens, color, depth


def test_detector_finds_every_marker_in_id_order(scene):
    """Every rendered marker is detected once, sorted by id."""
    lens, color, _ = scene
    det = MarkerDetector(DetectConfig())(color, lens)
    assert det.ids.tolist() == [0, 3, 5, 12]


def test_edge_refinement_brings_corners_within_half_a_pixel(scene):
    """Refined corners lie within 0.5 px of the projected true corners."""
    lens, color, _ = scene
    det = MarkerDetector(DetectConfig())(color)
    grey = color[:, :, 0].astype(np.float32)
    for mk, quad in zip(FINGER, det.corners, strict=True):
        refined = refine_quad(grey, quad, lens)
        assert np.abs(refined - lens.project(mk.corners())).max() < 0.5


def test_marker_centres_from_depth_and_pnp_are_sub_millimetre(scene):
    """Fused 3-D centres lie within 0.5 mm of the truth and normals within 6 degrees."""
    lens, color, depth = scene
    det = MarkerDetector(DetectConfig())(color, lens)
    obs = observe_markers(det, depth, lens, {m.id: m.size for m in FINGER}, Marker3DConfig())
    assert [o.id for o in obs] == [0, 3, 5, 12]
    for o, mk in zip(obs, FINGER, strict=True):
        assert np.linalg.norm(o.center - mk.center) < 5e-4
        assert np.degrees(np.arccos(np.clip(o.normal @ mk.rotation[:, 2], -1, 1))) < 6
        assert o.depth_pixels > 50


def test_markers_without_valid_depth_fall_back_to_pnp(scene):
    """With the depth map all invalid, centres still come from PnP, within 5% of range."""
    lens, color, depth = scene
    det = MarkerDetector(DetectConfig())(color, lens)
    obs = observe_markers(
        det, np.zeros_like(depth), lens, {m.id: m.size for m in FINGER}, Marker3DConfig()
    )
    for o, mk in zip(obs, FINGER, strict=True):
        assert np.isnan(o.z_depth) and o.depth_pixels == 0
        assert np.linalg.norm(o.center - mk.center) < 0.05 * mk.center[2]


def test_unknown_ids_are_ignored(scene):
    """Detections without a known size give no observation."""
    lens, color, depth = scene
    det = MarkerDetector(DetectConfig())(color, lens)
    obs = observe_markers(det, depth, lens, {3: 0.008}, Marker3DConfig())
    assert [o.id for o in obs] == [3]


def test_fusion_rejects_outliers_and_weights_inliers():
    """A far outlier is rejected; the mean follows the weights of the rest."""
    pts = np.array([[0, 0, 0], [0.001, 0, 0], [0.0, 0.001, 0], [0.5, 0.5, 0.5]])
    f = fuse_points(pts, np.array([1.0, 1.0, 2.0, 100.0]), FusionConfig(floor_m=0.002))
    assert f.count == 3 and f.rejected == 1
    np.testing.assert_allclose(f.position, [0.00025, 0.0005, 0.0], atol=1e-12)
    assert 0 < f.spread < 0.001


def test_fusion_of_nothing_is_nan():
    """No observations give NaN and a zero count."""
    f = fuse_points(np.zeros((0, 3)), np.zeros(0), FusionConfig())
    assert f.count == 0 and np.all(np.isnan(f.position))


def test_kabsch_recovers_a_rigid_motion():
    """Kabsch returns the rotation and translation that made the points."""
    rng = np.random.default_rng(1)
    src = rng.normal(size=(10, 3))
    r = rot("x", 20) @ rot("z", -35)
    t = np.array([0.1, -0.2, 0.3])
    r_est, t_est = kabsch(src, src @ r.T + t)
    np.testing.assert_allclose(r_est, r, atol=1e-12)
    np.testing.assert_allclose(t_est, t, atol=1e-12)


def test_registration_recovers_the_camera_pose():
    """From five wall markers, the camera pose is found within 1 mm and 0.3 degrees."""
    lens = default_lens(DIST)
    refs, r_cc, pos = wall_scene()
    r_cam = r_cc.T  # camera from cube
    planes = to_camera(refs, r_cc, pos)
    views = ReferenceViews("cam0", lens, refs, Marker3DConfig())
    detector = MarkerDetector(DetectConfig())
    for seed in range(3):
        color, depth = render(lens, planes, background_z=0.6, noise_m=0.0005, seed=seed)
        views.add(detector(color, lens), depth)
    reg = register_camera(views, RegistrationConfig())
    assert reg.marker_ids == tuple(m.id for m in refs)
    assert np.linalg.norm(reg.position - pos) < 1e-3
    angle = np.degrees(np.arccos(np.clip((np.trace(reg.rotation.T @ r_cc) - 1) / 2, -1, 1)))
    assert angle < 0.3
    assert reg.warnings == ()
    np.testing.assert_allclose(
        reg.to_cube(r_cam @ (refs[0].center - pos)), refs[0].center, atol=1e-3
    )


def test_registration_warns_about_too_few_reference_markers():
    """With two reference markers in view the pose is still found, with a warning saying so."""
    lens = default_lens()
    refs, r_cc, pos = wall_scene()
    views = ReferenceViews("cam0", lens, refs, Marker3DConfig())
    color, depth = render(lens, to_camera(refs[:2], r_cc, pos), background_z=0.6)
    views.add(MarkerDetector(DetectConfig())(color, lens), depth)
    reg = register_camera(views, RegistrationConfig(warn_markers=3))
    assert reg.marker_ids == (refs[0].id, refs[1].id)
    assert any("sees only 2 usable reference markers" in w for w in reg.warnings)
    assert (
        np.linalg.norm(reg.position - pos) < 5e-3
    )  # two coplanar markers: a weak, but usable, pose


def test_registration_leaves_out_a_reference_marker_that_moved():
    """A reference marker glued 1 cm away from its listed pose is left out, with a warning."""
    lens = default_lens()
    refs, r_cc, pos = wall_scene()
    moved = [
        *refs[:-1],
        MarkerPose(
            refs[-1].id,
            refs[-1].center + [0.01, 0, 0],
            refs[-1].normal,
            refs[-1].x_axis,
            refs[-1].size,
        ),
    ]
    views = ReferenceViews("cam0", lens, refs, Marker3DConfig())
    color, depth = render(lens, to_camera(moved, r_cc, pos), background_z=0.6)
    views.add(MarkerDetector(DetectConfig())(color, lens), depth)
    reg = register_camera(views, RegistrationConfig(warn_markers=3))
    assert refs[-1].id not in reg.marker_ids
    assert any(f"reference marker {refs[-1].id} disagrees" in w for w in reg.warnings)
    assert np.linalg.norm(reg.position - pos) < 1e-3
