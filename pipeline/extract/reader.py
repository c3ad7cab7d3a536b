"""Streaming, damage-tolerant reading of an MCAP recording, sample by sample.

A recording (see :mod:`pipeline.record`) holds per camera ``/camI/color/image_raw``,
``/camI/aligned_depth_to_color/image_raw`` and ``/camI/color/camera_info`` in Foxglove's
protobuf schemas, JSON sample start/end events, and a metadata record describing the rig.

Reading is split in two, so that memory stays bounded by one chunk plus one sample's frames,
whatever the file's size:

1. :func:`index_recording` finds every chunk (offset and time range) and every complete
   sample. With an intact summary section the chunk index gives the chunks, and only chunks
   holding event or calibration messages are opened. Without one (a recording cut short) the
   file is scanned record by record up to the last complete chunk. A chunk that fails its CRC
   or does not decompress is marked bad.
2. :func:`iter_samples` seeks straight to the chunks that cover a range of samples (the
   ``(path, range)`` task of a worker) and yields each sample's frames as soon as its end
   event has passed. A sample touching a bad chunk is reported lost, not guessed.

Reference: the MCAP specification, https://mcap.dev/spec.
"""

from __future__ import annotations

import io
import json
import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from pipeline.errors import RecordingError
from pipeline.extract import _decode
from pipeline.rig.camera import Intrinsics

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

MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True)
class Layout:
    """Topic names of a recording (RealSense ROS naming).

    Attributes:
        color: Colour topic template, ``{cam}`` replaced by ``cam0``, ``cam1``, ...
        depth: Aligned-depth topic template.
        info: Camera-calibration topic template.
        events: Topic of the JSON sample start/end events.
    """

    color: str = "/{cam}/color/image_raw"
    depth: str = "/{cam}/aligned_depth_to_color/image_raw"
    info: str = "/{cam}/color/camera_info"
    events: str = "/softik/sample"

    def camera_of(self, topic: str) -> tuple[str, str] | None:
        """(camera, kind) of a camera topic, kind in ``color``/``depth``/``info``; else None."""
        for kind in ("color", "depth", "info"):
            head, _, tail = getattr(self, kind).partition("{cam}")
            if (
                topic.startswith(head)
                and topic.endswith(tail)
                and len(topic) > len(head) + len(tail)
            ):
                cam = topic[len(head) : len(topic) - len(tail)]
                if "/" not in cam:
                    return cam, kind
        return None


@dataclass(frozen=True)
class ChunkRef:
    """A chunk of the recording: file offset of its record, log-time range [ns], and health."""

    offset: int
    start: int
    end: int
    ok: bool = True


@dataclass(frozen=True)
class SampleRef:
    """One sample: index, motor positions [steps], split and log-time window [start, end] [ns]."""

    index: int
    alpha: tuple[float, ...]
    split: str
    start: int
    end: int


@dataclass(frozen=True)
class RecordingIndex:
    """Everything about a recording except its frames.

    Attributes:
        path: The recording.
        size: File size [bytes].
        chunks: Every chunk found, in file order.
        samples: Complete samples (start and end events seen), in recording order.
        cameras: Camera names with colour, depth and calibration topics.
        lenses: Colour lens per camera (from ``camera_info``).
        depth_scales: Metres per depth unit per camera.
        channels: Channel id -> (topic, schema name, message encoding).
        metadata: The recording's metadata records, by name (values JSON-decoded when possible).
        topics: Every topic in the recording.
        planned: Number of samples the recording was meant to hold (-1 if unknown).
        damage: Human-readable notes on damage found while indexing.
    """

    path: str
    size: int
    chunks: tuple[ChunkRef, ...]
    samples: tuple[SampleRef, ...]
    cameras: tuple[str, ...]
    lenses: dict[str, Intrinsics]
    depth_scales: dict[str, float]
    channels: dict[int, tuple[str, str, str]]
    metadata: dict[str, Any]
    topics: tuple[str, ...]
    planned: int = -1
    damage: tuple[str, ...] = field(default=())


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


# ------------------------------------------------------------------------------------ index


def _open(path: str | os.PathLike[str]) -> io.BufferedReader:
    p = Path(path)
    if not p.is_file():
        raise RecordingError(
            f"recording {str(p)!r} not found; record one with `softik record --out {p}`"
        )
    fh = open(p, "rb")
    if fh.read(8) != MAGIC:
        fh.close()
        raise RecordingError(
            f"{p} is not an MCAP file (bad magic bytes); pass a recording made by `softik record`"
        )
    return fh


def _read_chunk(fh: io.BufferedReader, offset: int) -> Chunk:
    fh.seek(offset + 9)
    return Chunk.read(ReadDataStream(fh))


def _chunk_records(chunk: Chunk) -> list[Any] | None:
    """The records inside a chunk, or None when it fails its CRC or does not decompress."""
    try:
        return breakup_chunk(chunk, validate_crc=True)
    except Exception:  # noqa: BLE001  (zstd, CRC and parse errors all mean: this chunk is damaged)
        return None


def _scan(
    fh: io.BufferedReader, size: int
) -> tuple[list[ChunkRef], list[Metadata], list[Any], list[str]]:
    """Walk the top-level records from the start: chunks (not opened), metadata, schemas and channels."""
    chunks: list[ChunkRef] = []
    metas: list[Metadata] = []
    defs: list[Any] = []
    notes: list[str] = []
    pos = 8
    head = struct.Struct("<BQ")
    while pos + 9 <= size:
        fh.seek(pos)
        opcode, length = head.unpack(fh.read(9))
        if pos + 9 + length > size:
            notes.append(
                f"record at byte {pos} is cut short ({size - pos - 9} of {length} bytes): the file ends mid-record"
            )
            break
        if opcode == Opcode.CHUNK:
            start, end = struct.unpack("<QQ", fh.read(16))
            chunks.append(ChunkRef(pos, start, end))
        elif opcode == Opcode.METADATA:
            metas.append(Metadata.read(ReadDataStream(io.BytesIO(fh.read(length)))))
        elif opcode == Opcode.SCHEMA:
            defs.append(Schema.read(ReadDataStream(io.BytesIO(fh.read(length)))))
        elif opcode == Opcode.CHANNEL:
            defs.append(Channel.read(ReadDataStream(io.BytesIO(fh.read(length)))))
        elif opcode in (Opcode.DATA_END, Opcode.FOOTER):
            break
        elif opcode == 0 or opcode > 0x0F:
            notes.append(
                f"unknown record opcode {opcode:#x} at byte {pos}: the file is corrupted from there"
            )
            break
        pos += 9 + length
    return chunks, metas, defs, notes


def index_recording(path: str | os.PathLike[str], layout: Layout = Layout()) -> RecordingIndex:
    """Index a recording: chunks, complete samples, cameras, calibrations and metadata.

    Raises:
        RecordingError: The file is missing, not MCAP, or holds no sample or camera topics.
        ExtractError: A camera stream has an encoding extraction cannot read.
    """
    size = os.path.getsize(path)
    with _open(path) as fh:
        summary = None
        try:
            fh.seek(0)
            summary = SeekingReader(fh).get_summary()
        except (McapError, ValueError, struct.error, EOFError, OSError):
            summary = None  # no intact summary (cut short): scan the file instead
        notes: list[str] = []
        if summary is not None and summary.chunk_indexes:
            chunks = [
                ChunkRef(c.chunk_start_offset, c.message_start_time, c.message_end_time)
                for c in summary.chunk_indexes
            ]
            chunks.sort(key=lambda c: c.offset)
            channels = dict(summary.channels)
            schemas = dict(summary.schemas)
            fh.seek(0)
            metas = list(SeekingReader(fh).iter_metadata())
            wanted_chunks = {
                c.chunk_start_offset
                for c in summary.chunk_indexes
                if any(
                    channels[i].topic == layout.events
                    or (layout.camera_of(channels[i].topic) or ("", ""))[1] == "info"
                    for i in c.message_index_offsets
                    if i in channels
                )
            }
        else:
            chunks, metas, defs, notes = _scan(fh, size)
            schemas = {d.id: d for d in defs if isinstance(d, Schema)}
            channels = {d.id: d for d in defs if isinstance(d, Channel)}
            wanted_chunks = {c.offset for c in chunks}
        events: list[dict[str, Any]] = []
        infos: dict[str, Any] = {}
        checked: list[ChunkRef] = []
        for ref in chunks:
            if ref.offset not in wanted_chunks:
                checked.append(ref)
                continue
            records = _chunk_records(_read_chunk(fh, ref.offset))
            if records is None:
                notes.append(
                    f"chunk at byte {ref.offset} is damaged (bad CRC or compression); its messages are lost"
                )
                checked.append(ChunkRef(ref.offset, ref.start, ref.end, ok=False))
                continue
            checked.append(ref)
            for rec in records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message) and rec.channel_id in channels:
                    topic = channels[rec.channel_id].topic
                    if topic == layout.events:
                        events.append(_decode.event(rec.data, rec.log_time))
                    else:
                        cam = layout.camera_of(topic)
                        if cam and cam[1] == "info" and cam[0] not in infos:
                            schema = schemas.get(channels[rec.channel_id].schema_id)
                            infos[cam[0]] = _decode.calibration(
                                schema.name if schema else "",
                                channels[rec.channel_id].message_encoding,
                                rec.data,
                                topic,
                            )
    chan_info = {
        cid: (
            ch.topic,
            schemas[ch.schema_id].name if ch.schema_id in schemas else "",
            ch.message_encoding,
        )
        for cid, ch in channels.items()
    }
    topics = tuple(sorted({t for t, _, _ in chan_info.values()}))
    metadata = {m.name: {k: _maybe_json(v) for k, v in m.metadata.items()} for m in metas}
    return _assemble(
        str(path), size, checked, events, infos, chan_info, metadata, topics, layout, notes
    )


def _maybe_json(text: str) -> Any:
    try:
        return json.loads(text)
    except ValueError:
        return text


def _assemble(
    path, size, chunks, events, infos, chan_info, metadata, topics, layout, notes
) -> RecordingIndex:
    if not topics and notes:
        raise RecordingError(
            f"{path}: nothing usable to extract ({'; '.join(notes)}); re-record it"
        )
    if layout.events not in topics:
        raise RecordingError(
            f"{path}: topic {layout.events!r} (sample events) not in recording; available: {list(topics)}"
        )
    found: dict[str, set[str]] = {}
    for t in topics:
        cam = layout.camera_of(t)
        if cam:
            found.setdefault(cam[0], set()).add(cam[1])
    cameras = tuple(sorted(c for c, kinds in found.items() if kinds >= {"color", "depth", "info"}))
    if not cameras:
        want = [
            layout.color.format(cam="cam0"),
            layout.depth.format(cam="cam0"),
            layout.info.format(cam="cam0"),
        ]
        raise RecordingError(
            f"{path}: no camera with colour, aligned depth and camera_info topics (like {want}); available: {list(topics)}"
        )
    for _cid, (topic, schema, enc) in chan_info.items():
        cam = layout.camera_of(topic)
        if cam and cam[1] in ("color", "depth"):
            _decode.check_image_channel(schema, enc, topic)
    starts: dict[int, dict[str, Any]] = {}
    samples: list[SampleRef] = []
    for ev in sorted(events, key=lambda e: e["log_time"]):
        if ev["event"] == "start":
            starts[ev["sample"]] = ev
        elif ev["event"] == "end" and ev["sample"] in starts:
            st = starts.pop(ev["sample"])
            samples.append(
                SampleRef(
                    int(ev["sample"]),
                    tuple(st["alpha"]),
                    str(st["split"]),
                    int(st["log_time"]),
                    int(ev["log_time"]),
                )
            )
    lenses = {cam: infos[cam] for cam in cameras if cam in infos}
    scales = _decode.depth_scales(metadata, cameras)
    planned = _decode.planned_samples(metadata)
    return RecordingIndex(
        path=path,
        size=size,
        chunks=tuple(chunks),
        samples=tuple(samples),
        cameras=tuple(c for c in cameras if c in lenses),
        lenses=lenses,
        depth_scales=scales,
        channels=chan_info,
        metadata=metadata,
        topics=topics,
        planned=planned,
        damage=tuple(notes),
    )


# ---------------------------------------------------------------------------------- samples


def iter_samples(
    index: RecordingIndex, first: int, stop: int, layout: Layout = Layout(), grey: bool = False
) -> Iterator[SampleFrames]:
    """Yield the frames of samples ``index.samples[first:stop]``, one sample at a time.

    Only the chunks whose time range overlaps those samples are read, each once, in file order.
    With ``grey`` the colour frames come as uint8 (H, W) luma (all marker detection needs).
    """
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
    with _open(index.path) as fh:
        for ref in chunks:
            records = _chunk_records(_read_chunk(fh, ref.offset)) if ref.ok else None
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
                image = _decode.image(schema, msg.data, as_kind, index.channels[msg.channel_id][0])
                if kind == "color":
                    colors.setdefault(cam, []).append((msg.log_time, image))
                else:
                    depths.setdefault(cam, []).append(image)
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
