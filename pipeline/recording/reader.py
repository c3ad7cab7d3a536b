"""Streaming reading of a recording's frames, sample by sample, in bounded memory.

:func:`iter_samples` takes the :class:`~pipeline.recording.index.RecordingIndex` of a recording
and a range of samples (the ``(path, range)`` task of a worker), seeks straight to the chunks
that cover them, and yields each sample's frames as soon as its end event has passed, so memory
stays bounded by one chunk plus one sample's frames whatever the file's size. A sample touching
a damaged chunk is reported lost, not guessed. Colour and depth of a camera pair up in order.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from mcap.records import Message

from pipeline.recording.images import image
from pipeline.recording.index import (
    ChunkRef,
    RecordingIndex,
    SampleRef,
    chunk_records,
    index_recording,
    open_recording,
    read_chunk,
)
from pipeline.recording.layout import Layout

__all__ = [
    "Layout",
    "ChunkRef",
    "SampleRef",
    "RecordingIndex",
    "Frame",
    "SampleFrames",
    "index_recording",
    "iter_samples",
]


@dataclass(frozen=True)
class Frame:
    """One aligned RGB-D frame: colour uint8 (H, W, 3) RGB (or (H, W) grey), depth [m] float32 (H, W), 0 = invalid."""

    camera: str
    color: np.ndarray
    depth_m: np.ndarray
    log_time: int


@dataclass(frozen=True)
class SampleFrames:
    """A sample's frames, or why it was lost.

    Attributes:
        sample: The sample.
        frames: Frames by camera, in log-time order.
        lost: Empty for a complete sample; else the reason it could not be read.
    """

    sample: SampleRef
    frames: dict[str, list[Frame]]
    lost: str = ""


def iter_samples(
    index: RecordingIndex,
    first: int,
    stop: int,
    layout: Layout | None = None,
    grey: bool = False,
) -> Iterator[SampleFrames]:
    """Yield the frames of samples ``index.samples[first:stop]``, one sample at a time.

    Only the chunks whose time range overlaps those samples are read, each once, in file order.
    With ``grey`` the colour frames come as uint8 (H, W) luma (all marker detection needs).
    """
    layout = layout or Layout()
    todo = list(index.samples[first:stop])
    if not todo:
        return
    lo, hi = todo[0].start, todo[-1].end
    chunks = [c for c in index.chunks if c.end >= lo and c.start <= hi]
    kinds = {}
    for cid, (topic, schema, _enc) in index.channels.items():
        cam = layout.camera_of(topic)
        if cam and cam[0] in index.lenses and cam[1] in ("color", "depth"):
            kinds[cid] = (cam[0], cam[1], schema)
    colors: dict[str, list[tuple[int, np.ndarray]]] = {}
    depths: dict[str, list[np.ndarray]] = {}
    frames: dict[str, list[Frame]] = {}
    bad: list[tuple[int, int, str]] = []  # (start, end, reason) of damaged chunks
    k = 0
    with open_recording(index.path) as fh:
        for ref in chunks:
            records = chunk_records(read_chunk(fh, ref.offset)) if ref.ok else None
            if records is None:
                bad.append(
                    (
                        ref.start,
                        ref.end,
                        f"chunk at byte {ref.offset} is damaged (bad CRC or compression)",
                    )
                )
                continue
            msgs = sorted(
                (r for r in records if isinstance(r, Message) and r.channel_id in kinds),
                key=lambda m: m.log_time,
            )
            for msg in msgs:
                while k < len(todo) and msg.log_time > todo[k].end:
                    yield _finish(todo[k], frames, bad, index)
                    colors, depths, frames = {}, {}, {}
                    k += 1
                if k >= len(todo):
                    return
                if msg.log_time < todo[k].start:
                    continue
                cam, kind, schema = kinds[msg.channel_id]
                as_kind = "grey" if grey and kind == "color" else kind
                img = image(schema, msg.data, as_kind, index.channels[msg.channel_id][0])
                if kind == "color":
                    colors.setdefault(cam, []).append((msg.log_time, img))
                else:
                    depths.setdefault(cam, []).append(img)
                if colors.get(cam) and depths.get(cam):  # the i-th colour pairs with the i-th depth
                    t, color = colors[cam].pop(0)
                    depth = depths[cam].pop(0).astype(np.float32) * np.float32(
                        index.depth_scales[cam]
                    )
                    frames.setdefault(cam, []).append(Frame(cam, color, depth, t))
    while k < len(todo):
        yield _finish(todo[k], frames, bad, index)
        frames = {}
        k += 1


def _finish(
    sample: SampleRef,
    frames: dict[str, list[Frame]],
    bad: list[tuple[int, int, str]],
    index: RecordingIndex,
) -> SampleFrames:
    for start, end, reason in bad:
        if start <= sample.end and end >= sample.start:
            return SampleFrames(sample, {}, lost=reason)
    missing = [c for c in index.cameras if c not in frames]
    if missing:
        return SampleFrames(sample, {}, lost=f"no complete frame from {missing}")
    return SampleFrames(sample, frames)
