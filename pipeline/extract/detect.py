"""ArUco marker detection in colour frames, with sub-pixel corner refinement.

Wraps OpenCV's ``cv2.aruco.ArucoDetector`` (OpenCV >= 4.7 API): grey conversion, contour-based
square candidates, bit decoding in the chosen dictionary, then ``cornerSubPix`` refinement of
the four corners. Corners come back in ArUco order (top-left, top-right, bottom-right,
bottom-left as the marker is read), in pixel coordinates whose integer values are pixel centres.
Reference: Garrido-Jurado et al., "Automatic generation and detection of highly reliable
fiducial markers under occlusion", Pattern Recognition 47 (2014).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pipeline.cameras.aruco import aruco_dictionary
from pipeline.cameras.camera import Intrinsics
from pipeline.config.keys import default
from pipeline.errors import ConfigError
from pipeline.extract._edges import refine_quad

__all__ = ["DetectConfig", "Detections", "MarkerDetector"]


@dataclass(frozen=True)
class DetectConfig:
    """How markers are found.

    Attributes:
        refine_window: Half-size of the sub-pixel corner search window [px].
        refine_iterations: Maximum sub-pixel refinement iterations.
        refine_accuracy: Refinement stops when a corner moves less than this [px].
        min_perimeter_rate: Smallest marker perimeter, as a fraction of the image's larger side.
        edge_refine: Refine corners further by fitting the square's edges (:mod:`_edges`).
        threshold_window_min: Smallest adaptive-threshold window [px] (odd).
        threshold_window_max: Largest adaptive-threshold window [px]; each window costs a pass.
        threshold_window_step: Step between windows [px].
    """

    refine_window: int = default("extract.detect", "refine_window")
    refine_iterations: int = default("extract.detect", "refine_iterations")
    refine_accuracy: float = default("extract.detect", "refine_accuracy")
    min_perimeter_rate: float = default("extract.detect", "min_perimeter_rate")
    edge_refine: bool = default("extract.detect", "edge_refine")
    threshold_window_min: int = default("extract.detect", "threshold_window_min")
    threshold_window_max: int = default("extract.detect", "threshold_window_max")
    threshold_window_step: int = default("extract.detect", "threshold_window_step")

    def __post_init__(self) -> None:
        if self.refine_window < 1 or self.refine_iterations < 1 or not self.refine_accuracy > 0:
            raise ConfigError(
                "extract.detect refine_window, refine_iterations and refine_accuracy must be positive"
            )
        if (
            not 3 <= self.threshold_window_min <= self.threshold_window_max
            or self.threshold_window_step < 1
        ):
            raise ConfigError(
                "extract.detect: need 3 <= threshold_window_min <= threshold_window_max and threshold_window_step >= 1"
            )
        if not 0 < self.min_perimeter_rate < 4:
            raise ConfigError(
                f"extract.detect.min_perimeter_rate must be in (0, 4), got {self.min_perimeter_rate}"
            )


@dataclass(frozen=True)
class Detections:
    """Markers found in one colour frame, sorted by id.

    Attributes:
        ids: ArUco ids, shape (N,), int.
        corners: Corner pixels (u, v) [px] in ArUco order, shape (N, 4, 2).
    """

    ids: np.ndarray
    corners: np.ndarray

    def __post_init__(self) -> None:
        ids = np.asarray(self.ids, dtype=np.int64).reshape(-1)
        corners = np.asarray(self.corners, dtype=np.float64).reshape(ids.size, 4, 2)
        object.__setattr__(self, "ids", ids)
        object.__setattr__(self, "corners", corners)

    def select(self, wanted: np.ndarray) -> Detections:
        """The detections whose id is in ``wanted``."""
        keep = np.isin(self.ids, wanted)
        return Detections(self.ids[keep], self.corners[keep])


class MarkerDetector:
    """A configured ArUco detector; build once per process, call per frame.

    Args:
        config: How markers are found (``[extract.detect]``).
        dictionary: The markers' ArUco dictionary (``[rig.markers] dictionary``, a fact of the
            rig that the recording stores).

    Raises:
        ConfigError: ``dictionary`` is not one OpenCV predefines.
    """

    def __init__(
        self, config: DetectConfig, dictionary: str = default("rig.markers", "dictionary")
    ) -> None:
        self.config = config
        self.dictionary = dictionary
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        params.cornerRefinementWinSize = config.refine_window
        params.cornerRefinementMaxIterations = config.refine_iterations
        params.cornerRefinementMinAccuracy = config.refine_accuracy
        params.minMarkerPerimeterRate = config.min_perimeter_rate
        params.adaptiveThreshWinSizeMin = config.threshold_window_min
        params.adaptiveThreshWinSizeMax = config.threshold_window_max
        params.adaptiveThreshWinSizeStep = config.threshold_window_step
        params.relativeCornerRefinmentWinSize = (
            1.0  # the default 0.3 module shrinks the window to 1 px on small markers
        )
        self._detector = cv2.aruco.ArucoDetector(aruco_dictionary(dictionary), params)

    def __call__(
        self,
        color: np.ndarray,
        lens: Intrinsics | None = None,
        ids: frozenset[int] | None = None,
        roi: tuple[int, int, int, int] | None = None,
    ) -> Detections:
        """Detect markers in a colour frame.

        Args:
            color: RGB image, uint8, shape (H, W, 3); a grey image (H, W) is accepted too.
            lens: The camera's lens; with it (and ``edge_refine``) corners are edge-refined.
            ids: Keep only these marker ids (and refine only them); default all.
            roi: Search only the pixel box (x0, y0, x1, y1); corners stay in full-frame pixels.

        Returns:
            The decoded markers, one per id (if an id is decoded twice, the larger quad wins).
        """
        grey = cv2.cvtColor(color, cv2.COLOR_RGB2GRAY) if color.ndim == 3 else color
        x0, y0 = (roi[0], roi[1]) if roi is not None else (0, 0)
        view = grey[roi[1] : roi[3], roi[0] : roi[2]] if roi is not None else grey
        corners, found, _ = self._detector.detectMarkers(view)
        if found is None or len(found) == 0:
            return Detections(np.zeros(0, dtype=np.int64), np.zeros((0, 4, 2)))
        found = np.asarray(found, dtype=np.int64).reshape(-1)
        quads = np.stack([np.asarray(c, dtype=np.float64).reshape(4, 2) for c in corners]) + [
            x0,
            y0,
        ]  # (N, 4, 2)
        best: dict[int, int] = {}
        for i, mid in enumerate(found.tolist()):
            if mid not in best or _area(quads[i]) > _area(quads[best[mid]]):
                best[mid] = i
        order = [best[k] for k in sorted(best) if ids is None or k in ids]
        quads = quads[order]
        if lens is not None and self.config.edge_refine:
            g = grey.astype(np.float32)
            quads = np.array([refine_quad(g, q, lens) for q in quads]).reshape(-1, 4, 2)
        return Detections(found[order], quads.reshape(-1, 4, 2))


def _area(quad: np.ndarray) -> float:
    x, y = quad[:, 0], quad[:, 1]
    return 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
