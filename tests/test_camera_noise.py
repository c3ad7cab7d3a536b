"""Sensor noise properties measured on rendered frames: colour shot noise, depth edges, jitter."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from finger_states import arc_state

from pipeline.cameras.camera import Intrinsics
from pipeline.rig.noise import NoiseModel
from pipeline.rig.scene import Scene, aruco_detector
from pipeline.rig.virtual_camera import CameraPose, VirtualCamera, VirtualCameraConfig


def _camera(noise: NoiseModel, seed: int = 1) -> VirtualCamera:
    scene = Scene()
    scene.set_finger_state(arc_state(0.0))
    config = VirtualCameraConfig(
        "test",
        Intrinsics(640, 480, 500.0, 500.0, 319.5, 239.5),
        CameraPose.look_at([0.0, -0.14, 0.25], [0.0, 0.0, 0.25]),
    )
    return VirtualCamera(config, scene, noise, seed=seed)


def test_colour_noise_variance_grows_with_signal() -> None:
    """On flat walls the colour noise variance is shot_gain * I + read_noise^2, within 20 %."""
    noise = NoiseModel(blur_sigma=0.0, exposure_sigma=0.0, shot_gain=2.0, read_noise=2.0)
    cam = _camera(noise)
    exact = cam.render_exact()[0][..., 1].astype(float)  # green channel
    frames = np.stack([cam.capture().color[..., 1].astype(float) for _ in range(4)])
    values, counts = np.unique(exact, return_counts=True)
    levels = values[np.argsort(counts)[-2:]]  # the two largest flat surfaces
    assert abs(levels[1] - levels[0]) > 30
    for level in levels:
        mask = np.broadcast_to(exact == level, frames.shape)
        measured = np.var(frames[mask] - level)
        assert measured == pytest.approx(noise.shot_gain * level + noise.read_noise**2, rel=0.2)


def test_depth_edges_get_invalid_and_flying_pixels() -> None:
    """Pixels at the finger's silhouette read 0 or a depth between the finger and the wall."""
    noise = NoiseModel(
        depth_k=0.0, invalid_random=0.0, invalid_edge=0.5, flying=0.3, grazing_deg=90.0
    )
    cam = _camera(noise)
    exact = cam.render_exact()[1]
    near, far = cv2.erode(exact, None), cv2.dilate(exact, None)
    edge = (far - near) > noise.edge_threshold
    z = cam.capture().depth_m()
    assert np.isfinite(z[~edge]).all()  # no dropouts away from edges
    invalid = ~np.isfinite(z[edge])
    flying = np.isfinite(z[edge]) & (z[edge] > near[edge] + 2e-3) & (z[edge] < far[edge] - 2e-3)
    assert invalid.mean() == pytest.approx(0.7 * 0.5, abs=0.08)
    assert flying.mean() > 0.15


def test_noisy_frames_still_show_the_markers() -> None:
    """With the default noise every finger marker is still detected, corners within 1 px."""
    cam = _camera(NoiseModel())
    state = cam.scene.finger_state
    corners, ids, _ = aruco_detector().detectMarkers(
        cv2.cvtColor(cam.capture().color, cv2.COLOR_RGB2GRAY)
    )
    found = {int(i): c[0] for i, c in zip(ids.ravel(), corners, strict=True)}
    for m in state.markers:
        assert m.id in found
        assert np.abs(found[m.id] - cam.project_truth(m.corners())).max() < 1.0


def test_jitter_shifts_each_frame() -> None:
    """With jitter on, a marker's detected position moves from frame to frame by about jitter_px."""
    cam = _camera(NoiseModel(jitter_px=0.5))
    centres = []
    for _ in range(6):
        corners, ids, _ = aruco_detector().detectMarkers(
            cv2.cvtColor(cam.capture().color, cv2.COLOR_RGB2GRAY)
        )
        centres.append(corners[list(ids.ravel()).index(2)][0].mean(0))
    spread = np.std(np.array(centres), axis=0).mean()
    assert 0.15 < spread < 1.5
