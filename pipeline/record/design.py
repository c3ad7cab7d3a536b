"""The camera data of an adaptive recording's samples so far, for its next placement.

While an adaptive plan records, the finished segments of samples 0..n-1 are merged, as the
final merge would (same channels and metadata, uncompressed), into ``design.mcap`` in the
recording's ``.parts`` folder; the extract stage runs on it as on any recording
(:func:`pipeline.extract.cli_support.run_from_params`: the ``[extract]`` and ``[compute]``
tables, the rig description stored in the metadata) into ``design.parquet`` beside it; its
rows become the :class:`~pipeline.models.FitData` the placement fits. Both files go with the
folder when the recording is merged. Extraction depends only on the segments' contents, so
a resumed run finds the same shapes, and the same placement, as the run it resumes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from pipeline.errors import RecordingError
from pipeline.models.fit import FitData
from pipeline.record.segments import Parts, merge
from pipeline.recording import Channels, read_messages
from pipeline.recording.messages import read_event
from pipeline.table import read_table

if TYPE_CHECKING:
    from pipeline.config.params import Params

__all__ = ["design_data", "recorded_alpha"]


def design_data(
    parts: Parts,
    samples: int,
    channels: Channels,
    metadata: dict[str, dict[str, str]],
    params: Params,
    progress: Callable[[int, int], None] | None = None,
) -> FitData:
    """Merge and extract samples 0..samples-1; their design rows as training data.

    ``progress`` is called with (samples extracted, samples) as extraction goes.

    Raises:
        ExtractError: Nothing could be extracted, or a camera could not be registered.
        FitError: A marker is never seen in them.
    """
    from pipeline.extract.cli_support import run_from_params

    interim, table_path = parts.folder / "design.mcap", parts.folder / "design.parquet"
    merge(parts, samples, channels, metadata, 64 << 20, into=interim)
    run_from_params(interim, table_path, params, quiet=True, progress=progress)
    table = read_table(table_path)
    return FitData.from_table(table.subset(np.asarray(table.split) == "grid"))


def recorded_alpha(parts: Parts, sample: int, channels: Channels) -> np.ndarray:
    """The motor positions [steps], shape (P,), that segment ``sample`` was recorded at.

    Raises:
        RecordingError: The segment is damaged or does not open with its start event.
    """
    topics = {c[0]: i for i, c in enumerate(channels)}
    for m in read_messages(parts.path(sample), topics):
        event = read_event(m.data, m.log_time)
        if event["event"] == "start" and event["sample"] == sample:
            return np.asarray(event["alpha"], dtype=np.int64)
        break
    raise RecordingError(f"segment {parts.path(sample)} does not open with its start event")
