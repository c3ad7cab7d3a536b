"""recording: the softik MCAP format, defined once; ``record`` writes through it, ``extract`` reads through it.

- :mod:`.layout`: magic bytes, topic names, schemas, channel list (the only place they are spelt);
- :mod:`.images` and :mod:`.messages`: the bytes of each message, encoded and decoded;
- :mod:`.metadata`: the ``softik.recording`` metadata record, written and read;
- :mod:`.writer`: writing an MCAP stream (and re-reading a written one);
- :mod:`.source`: where a recording is read from (a path or an fsspec URL);
- :mod:`.index` and :mod:`.reader`: indexing a recording (chunks, samples, cameras) and
  streaming its frames sample by sample.

Reference: the MCAP specification, https://mcap.dev/spec. Names are loaded on first use, so
``import pipeline.recording`` stays light.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "Channels": "pipeline.recording.layout",
    "Layout": "pipeline.recording.layout",
    "Message": "pipeline.recording.writer",
    "write_mcap": "pipeline.recording.writer",
    "read_messages": "pipeline.recording.writer",
    "RecordingIndex": "pipeline.recording.index",
    "index_recording": "pipeline.recording.index",
    "Frame": "pipeline.recording.reader",
    "SampleFrames": "pipeline.recording.reader",
    "iter_samples": "pipeline.recording.reader",
    "read_metadata": "pipeline.recording.metadata",
    "read_spec_hash": "pipeline.recording.metadata",
    "message_counts": "pipeline.recording.metadata",
    "metadata_record": "pipeline.recording.metadata",
    "decode_image": "pipeline.recording.images",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'pipeline.recording' has no attribute {name!r}")
