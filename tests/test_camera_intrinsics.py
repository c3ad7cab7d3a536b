"""Intrinsics: RealSense distortion models, and agreement with OpenCV's Brown-Conrady."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from pipeline.cameras.camera import DISTORTION_MODELS, Intrinsics, RGBDFrame

COEFFS = (0.08, -0.15, 0.001, -0.0015, 0.04)


def _points(n: int = 200) -> np.ndarray:
    rng = np.random.default_rng(1)
    return np.column_stack(
        [rng.uniform(-0.15, 0.15, n), rng.uniform(-0.1, 0.1, n), rng.uniform(0.2, 0.6, n)]
    )


@pytest.mark.parametrize("model", DISTORTION_MODELS)
def test_deproject_inverts_project(model: str) -> None:
    """Deprojecting a projected point at its depth gives the point back, for every model."""
    intr = Intrinsics(640, 480, 615.0, 612.0, 321.3, 238.7, model, COEFFS)
    pts = _points()
    back = intr.deproject(intr.project(pts), pts[:, 2])
    np.testing.assert_allclose(back, pts, atol=1e-9)


def test_brown_conrady_matches_opencv() -> None:
    """brown_conrady projects like cv2.projectPoints and deprojects like cv2.undistortPoints."""
    intr = Intrinsics(640, 480, 615.0, 612.0, 321.3, 238.7, "brown_conrady", COEFFS)
    pts = _points()
    ref, _ = cv2.projectPoints(
        pts, np.zeros(3), np.zeros(3), intr.camera_matrix(), intr.dist_coeffs()
    )
    np.testing.assert_allclose(intr.project(pts), ref[:, 0], atol=1e-6)
    und = cv2.undistortPoints(
        ref,
        intr.camera_matrix(),
        intr.dist_coeffs(),
        criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12),
    )
    np.testing.assert_allclose(intr.pixel_rays(ref[:, 0]), und[:, 0], atol=1e-7)


def test_intrinsics_reject_unknown_model() -> None:
    """An unknown distortion model is refused with the list of known ones."""
    with pytest.raises(ValueError, match="brown_conrady"):
        Intrinsics(640, 480, 615.0, 615.0, 320.0, 240.0, "fisheye")


def test_frame_rejects_wrong_dtype() -> None:
    """An RGBDFrame with float depth is refused."""
    intr = Intrinsics(4, 3, 5.0, 5.0, 2.0, 1.0)
    with pytest.raises(ValueError, match="uint16"):
        RGBDFrame(
            np.zeros((3, 4, 3), np.uint8), np.zeros((3, 4)), 1e-4, intr, "x", 0, 0.0, "simulation"
        )


def test_intrinsics_survive_a_dict_round_trip() -> None:
    """from_dict(to_dict()) gives equal intrinsics; a missing field is refused."""
    intr = Intrinsics(640, 480, 615.0, 612.0, 321.3, 238.7, "brown_conrady", COEFFS)
    assert Intrinsics.from_dict(intr.to_dict()) == intr
    with pytest.raises(ValueError, match="fx"):
        Intrinsics.from_dict({"width": 640, "height": 480})
