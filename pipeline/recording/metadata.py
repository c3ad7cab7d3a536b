"""The ``softik.recording`` metadata record: what ``record`` writes in it and how it is read back.

The record's values are strings (MCAP metadata is a string map); the structured ones hold
canonical JSON (:data:`JSON_FIELDS`). It also gives a finished file's message counts. The frames
themselves are read through :mod:`.index` and :mod:`.reader`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader

from pipeline import __version__
from pipeline._io import canonical_json
from pipeline.errors import RecordingError
from pipeline.recording.layout import LAYOUT_VERSION, METADATA_NAME

__all__ = [
    "JSON_FIELDS",
    "metadata_record",
    "read_metadata",
    "read_spec_hash",
    "message_counts",
    "depth_scales",
    "planned_samples",
]

JSON_FIELDS = (
    "rig",
    "params",
    "plan",
    "seed",
    "record",
    "depth_scales",
    "serials",
    "topics",
    "home",
)


def metadata_record(
    spec_sha256: str,
    rig: dict[str, Any],
    tables: dict[str, Any],
    plan: dict[str, Any],
    seed: dict[str, Any],
    record: dict[str, Any],
    topics: Sequence[str],
    home: dict[str, Any] | None = None,
) -> dict[str, dict[str, str]]:
    """The metadata records of a recording, by name (one: ``softik.recording``).

    Args:
        spec_sha256: Hash of everything the recording depends on.
        rig: The rig's description (``cameras`` with ``name``, ``serial``, ``depth_scale``).
        tables: The parameter tables recorded (as given).
        plan: The plan's summary.
        seed: Robot and sensor-noise seeds actually used.
        record: The record stage's settings.
        topics: Every channel's topic, in registration order.
        home: What homing found (taut points in the board's power-on steps), if it homed.
    """
    cams = rig["cameras"]
    extra = {"home": canonical_json(home)} if home is not None else {}
    return {
        METADATA_NAME: {
            "layout_version": str(LAYOUT_VERSION),
            "software_version": f"softik {__version__}",
            "spec_sha256": spec_sha256,
            "rig": canonical_json(rig),
            "params": canonical_json(tables),
            "plan": canonical_json(plan),
            "seed": canonical_json(seed),
            "record": canonical_json(record),
            "depth_scales": canonical_json({c["name"]: c["depth_scale"] for c in cams}),
            "serials": canonical_json({c["name"]: c["serial"] for c in cams}),
            "topics": canonical_json(list(topics)),
            **extra,
        }
    }


def read_metadata(path: str | Path) -> dict[str, Any]:
    """The ``softik.recording`` metadata of a finished recording, JSON fields parsed.

    Raises:
        RecordingError: Not an MCAP file, unfinished (no summary), or not a softik recording.
    """
    try:
        with open(path, "rb") as fh:
            reader = make_reader(fh)
            for meta in reader.iter_metadata():
                if meta.name == METADATA_NAME:
                    data: dict[str, Any] = dict(meta.metadata)
                    for key in JSON_FIELDS:
                        if key in data:
                            data[key] = json.loads(data[key])
                    return data
    except (McapError, OSError, ValueError, EOFError) as e:
        raise RecordingError(
            f"{path} is not a readable MCAP recording ({type(e).__name__}: {e})"
        ) from e
    raise RecordingError(
        f"{path} has no {METADATA_NAME!r} metadata record; it was not written by softik record"
    )


def read_spec_hash(path: str | Path) -> str | None:
    """The parameter hash a finished recording was made with; None if it has none or is unreadable."""
    try:
        return read_metadata(path).get("spec_sha256")
    except RecordingError:
        return None


def message_counts(path: str | Path) -> dict[str, int]:
    """Messages per topic, from the file's summary statistics.

    Raises:
        RecordingError: The file has no summary (unfinished or truncated).
    """
    try:
        with open(path, "rb") as fh:
            summary = make_reader(fh).get_summary()
    except (McapError, OSError, ValueError, EOFError) as e:
        raise RecordingError(f"{path} is not a readable MCAP recording ({e})") from e
    if summary is None or summary.statistics is None:
        raise RecordingError(f"{path} has no summary; it is unfinished or truncated")
    counts = summary.statistics.channel_message_counts
    return {ch.topic: counts.get(cid, 0) for cid, ch in summary.channels.items()}


def depth_scales(metadata: dict[str, Any], cameras: tuple[str, ...]) -> dict[str, float]:
    """Metres per depth unit for each camera, from the recording's metadata.

    Raises:
        RecordingError: A camera has no depth scale in the metadata.
    """
    found: dict[str, float] = {}
    for record in metadata.values():
        scales = record.get("depth_scales") if isinstance(record, dict) else None
        if isinstance(scales, str):
            scales = json.loads(scales)
        if isinstance(scales, dict):
            found.update({str(k): float(v) for k, v in scales.items()})
    missing = [c for c in cameras if c not in found]
    if missing:
        raise RecordingError(
            f"recording metadata has no depth scale for cameras {missing} (key 'depth_scales'); it was not written by softik record"
        )
    return found


def planned_samples(metadata: dict[str, Any]) -> int:
    """The number of samples the recording's plan holds, or -1 if the metadata does not say."""
    for record in metadata.values():
        plan = record.get("plan") if isinstance(record, dict) else None
        if isinstance(plan, dict) and "samples" in plan:
            try:
                return int(plan["samples"])
            except (TypeError, ValueError):
                return -1
    return -1
