"""Reading a softik recording's file-level facts: its metadata record and its message counts.

Readers of the images themselves (``extract``) iterate the file with ``mcap.reader`` and decode
frames with :func:`pipeline.record.layout.decode_image`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader

from pipeline.errors import RecordingError
from pipeline.record.layout import METADATA_NAME

__all__ = ["read_metadata", "read_spec_hash", "message_counts"]

_JSON_FIELDS = ("rig", "params", "plan", "seed", "record", "depth_scales", "serials", "topics")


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
                    for key in _JSON_FIELDS:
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
