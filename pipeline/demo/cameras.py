"""The demo's camera poses, registered the way ``extract`` registers a recording's cameras.

The cameras' poses in the cube frame come from the reference markers they see, with the extract
stage's own detector and registration (:mod:`pipeline.extract.registration`: PnP and depth on
the markers' printed poses, refined jointly, a partly hidden marker left out), configured by
the same ``[extract.*]`` tables. The demo never reads the simulator's camera poses.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from pipeline.cameras.camera import RGBDFrame
from pipeline.errors import CameraError, ExtractError

if TYPE_CHECKING:
    from pipeline.config.params import Params

__all__ = ["register_cameras"]


def register_cameras(frames: Sequence[Sequence[RGBDFrame]], params: Params) -> list[Any]:
    """Each camera's pose from its frames of the empty cube (finger present, no ball).

    Args:
        frames: Per camera, the frames to pool (one or more).
        params: The parameters (``[extract.*]``, ``[cameras.reference_markers]``).

    Returns:
        One :class:`~pipeline.extract.registration.CameraRegistration` per camera, with
        ``to_cube(points)`` and ``position``.

    Raises:
        CameraError: A camera sees too few reference markers.
    """
    from pipeline.extract.detect import MarkerDetector
    from pipeline.extract.registration import ReferenceViews, register_camera

    settings = params.extract_config().settings
    detector = MarkerDetector(settings.detect, settings.dictionary)
    ref_ids = frozenset(m.id for m in settings.references)
    poses = []
    for i, views_of_cam in enumerate(frames):
        views = ReferenceViews(
            f"cam{i}", views_of_cam[0].intrinsics, settings.references, settings.markers
        )
        for f in views_of_cam:
            views.add(detector(f.color, f.intrinsics, ids=ref_ids), f.depth_m())
        try:
            poses.append(register_camera(views, settings.registration))
        except ExtractError as e:
            raise CameraError(str(e)) from e
    return poses
