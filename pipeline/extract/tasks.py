"""The units of work of the extract stage: pure top-level functions over (recording, samples).

Each task takes a :class:`~pipeline.recording.index.RecordingIndex` (which carries the path),
a range of samples and frozen settings, reads only the chunks it needs, and returns plain
results. Nothing is shared between tasks, so they can run in any process, on any machine that
sees the file, in any order; the stage puts their results back in sample order.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from pipeline.cameras.marker import MarkerPose
from pipeline.config.frozen import frozen
from pipeline.config.keys import default
from pipeline.errors import ExtractError
from pipeline.extract.body import Body, image_roi
from pipeline.extract.centerline import CenterlineConfig, axis_points, fit_centerline
from pipeline.extract.detect import DetectConfig, MarkerDetector
from pipeline.extract.fusion import FusionConfig, fuse_points, view_weight
from pipeline.extract.markers3d import Marker3DConfig, observe_markers
from pipeline.extract.registration import (
    CameraRegistration,
    ReferenceViews,
    RegistrationConfig,
    register_camera,
)
from pipeline.recording.index import RecordingIndex
from pipeline.recording.layout import Layout
from pipeline.recording.reader import iter_samples

__all__ = ["Settings", "SampleResult", "register_task", "markers_task", "centerline_task"]


@dataclass(frozen=True)
class Settings:
    """Everything a task needs besides the recording.

    Attributes:
        finger_sizes: Side [m] of each robot marker, by id (the ids of the shape vector);
            kept read-only (a :class:`~pipeline.config.frozen.ReadOnlyDict`).
        references: The cube's reference markers (cube-frame poses, known from its build).
        dictionary: The ArUco dictionary of every marker (``[rig.markers] dictionary``).
        detect: Marker detection settings.
        markers: Per-detection 3-D settings.
        fusion: Fusion settings.
        registration: Registration limits.
        registration_samples: Samples whose frames are pooled for registration.
        layout: Topic names.
        centerline: Centerline settings (``centerline`` mode).
        body: The robot's base, radius and colour and the cube's extent (``centerline`` mode).
    """

    finger_sizes: Mapping[int, float]
    references: tuple[MarkerPose, ...]
    dictionary: str = default("rig.markers", "dictionary")
    detect: DetectConfig = field(default_factory=DetectConfig)
    markers: Marker3DConfig = field(default_factory=Marker3DConfig)
    fusion: FusionConfig = field(default_factory=FusionConfig)
    registration: RegistrationConfig = field(default_factory=RegistrationConfig)
    registration_samples: int = 3
    layout: Layout = field(default_factory=Layout)
    centerline: CenterlineConfig = field(default_factory=CenterlineConfig)
    body: Body | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "finger_sizes", frozen(self.finger_sizes))

    @property
    def marker_ids(self) -> list[int]:
        """Robot marker ids in shape-vector order."""
        return sorted(self.finger_sizes)


@dataclass(frozen=True)
class SampleResult:
    """One sample's shape, or why it was lost.

    Attributes:
        sample: Sample number.
        alpha: Motor positions [steps], shape (P,).
        split: ``grid`` or ``random``.
        positions: Fused marker positions [m], cube frame, shape (M, 3), NaN where unseen.
        counts: Observations fused per marker, shape (M,).
        spread: RMS spread of the fused observations [m], shape (M,), NaN where unseen.
        frames: Frames read.
        lost: Empty, or why the sample could not be read.
    """

    sample: int
    alpha: np.ndarray
    split: str
    positions: np.ndarray
    counts: np.ndarray
    spread: np.ndarray
    frames: int
    lost: str = ""


@lru_cache(maxsize=4)
def _detector(config: DetectConfig, dictionary: str) -> MarkerDetector:
    return MarkerDetector(config, dictionary)


def register_task(index: RecordingIndex, settings: Settings) -> dict[str, CameraRegistration]:
    """Register every camera from the reference markers in the first complete samples.

    Raises:
        ExtractError: A camera saw too few reference markers.
    """
    detector = _detector(settings.detect, settings.dictionary)
    views = {
        cam: ReferenceViews(cam, index.lenses[cam], settings.references, settings.markers)
        for cam in index.cameras
    }
    ref_ids = frozenset(m.id for m in settings.references)
    used = 0
    for sf in iter_samples(index, 0, len(index.samples), settings.layout, grey=True):
        if sf.lost:
            continue
        for cam, frames in sf.frames.items():
            for fr in frames:
                views[cam].add(detector(fr.color, index.lenses[cam], ids=ref_ids), fr.depth_m)
        used += 1
        if used >= settings.registration_samples:
            break
    return {cam: register_camera(v, settings.registration) for cam, v in views.items()}


def _unseen(sample, alpha: np.ndarray, m: int, frames: int = 0, lost: str = "") -> SampleResult:
    """A sample in which none of its m points was seen (NaN, no observations)."""
    return SampleResult(
        sample.index,
        alpha,
        sample.split,
        np.full((m, 3), np.nan),
        np.zeros(m, np.int64),
        np.full(m, np.nan),
        frames,
        lost,
    )


def markers_task(
    index: RecordingIndex,
    first: int,
    stop: int,
    settings: Settings,
    registrations: dict[str, CameraRegistration],
) -> list[SampleResult]:
    """Marker positions of samples ``index.samples[first:stop]``, fused over frames and cameras."""
    detector = _detector(settings.detect, settings.dictionary)
    ids = settings.marker_ids
    wanted = frozenset(ids)
    rois = {}
    if settings.body is not None:
        rois = {
            cam: image_roi(settings.body, registrations[cam], index.lenses[cam])
            for cam in registrations
        }
    m = len(ids)
    out: list[SampleResult] = []
    for sf in iter_samples(index, first, stop, settings.layout, grey=True):
        s = sf.sample
        alpha = np.asarray(s.alpha, dtype=float)
        if sf.lost:
            out.append(_unseen(s, alpha, m, lost=sf.lost))
            continue
        pts: dict[int, list[np.ndarray]] = {i: [] for i in ids}
        wts: dict[int, list[float]] = {i: [] for i in ids}
        n_frames = 0
        for cam in sorted(sf.frames):
            reg, lens = registrations[cam], index.lenses[cam]
            for fr in sf.frames[cam]:
                n_frames += 1
                det = detector(fr.color, lens, ids=wanted, roi=rois.get(cam))
                for o in observe_markers(
                    det, fr.depth_m, lens, settings.finger_sizes, settings.markers
                ):
                    pts[o.id].append(reg.to_cube(o.center[None, :])[0])
                    wts[o.id].append(
                        float(view_weight(np.array([o.cos_view]), np.array([o.center[2]]))[0])
                    )
        positions = np.full((m, 3), np.nan)
        counts = np.zeros(m, dtype=np.int64)
        spread = np.full(m, np.nan)
        for j, mid in enumerate(ids):
            if pts[mid]:
                f = fuse_points(np.array(pts[mid]), np.array(wts[mid]), settings.fusion)
                positions[j], counts[j], spread[j] = f.position, f.count, f.spread
        out.append(SampleResult(s.index, alpha, s.split, positions, counts, spread, n_frames))
    return out


def centerline_task(
    index: RecordingIndex,
    first: int,
    stop: int,
    settings: Settings,
    registrations: dict[str, CameraRegistration],
) -> list[SampleResult]:
    """Backbone stations of samples ``index.samples[first:stop]``, from every camera's point cloud.

    Raises:
        ExtractError: The settings carry no :class:`Body` (the rig description lacks it).
    """
    if settings.body is None:
        raise ExtractError(
            "centerline mode needs the robot's base, radius and colour ([rig.finger], [cameras.scene])"
        )
    cfg, k = settings.centerline, settings.centerline.stations
    out: list[SampleResult] = []
    for sf in iter_samples(index, first, stop, settings.layout):
        s = sf.sample
        alpha = np.asarray(s.alpha, dtype=float)
        if sf.lost:
            out.append(_unseen(s, alpha, k, lost=sf.lost))
            continue
        pts, n_frames = [], 0
        for cam in sorted(sf.frames):
            for fr in sf.frames[cam]:
                n_frames += 1
                pts.append(
                    axis_points(
                        fr.color,
                        fr.depth_m,
                        index.lenses[cam],
                        registrations[cam],
                        settings.body,
                        cfg,
                    )
                )
        fit = fit_centerline(np.concatenate(pts) if pts else np.zeros((0, 3)), settings.body, cfg)
        if fit is None:
            out.append(_unseen(s, alpha, k, frames=n_frames))
        else:
            out.append(
                SampleResult(
                    s.index, alpha, s.split, fit.positions, fit.counts, fit.spread, n_frames
                )
            )
    return out
