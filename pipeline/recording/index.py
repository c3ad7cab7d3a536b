"""The index of an MCAP recording: its chunks, complete samples, cameras and metadata.

A recording (topics and schemas: :mod:`.layout`) holds per camera a colour, an aligned-depth
and a calibration topic in Foxglove's protobuf schemas, JSON sample start/end events, and a
metadata record describing the rig (:mod:`.metadata`).

:func:`index_recording` finds every chunk (offset and time range) and every complete sample.
With an intact summary section its chunk index gives the chunks, and only chunks holding event
or calibration messages are opened. The summary counts as intact when its CRC (the footer's
``summary_crc``) matches and every chunk index points at a chunk record with the indexed time
range. Without one (a recording cut short), or with a damaged one (noted as a warning), the
file is scanned record by record up to the last complete record. A chunk that fails its CRC or does not
decompress is marked bad. :mod:`.reader` then seeks straight to the chunks a worker needs; the
recording is a path or an fsspec URL (:mod:`source`), opened by whichever process reads it.

Reference: the MCAP specification, https://mcap.dev/spec.
"""

from __future__ import annotations

import io
import json
import os
import struct
import zlib
from dataclasses import dataclass, field
from typing import IO, Any

from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from pipeline.cameras.camera import Intrinsics
from pipeline.errors import RecordingError
from pipeline.recording import source
from pipeline.recording.images import check_image_channel
from pipeline.recording.layout import MAGIC, Layout
from pipeline.recording.messages import read_calibration, read_event
from pipeline.recording.metadata import depth_scales, planned_samples

__all__ = [
    "Layout",
    "ChunkRef",
    "SampleRef",
    "RecordingIndex",
    "index_recording",
    "open_recording",
    "read_chunk",
    "chunk_records",
]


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


def open_recording(path: str | os.PathLike[str]) -> IO[bytes]:
    """Open a recording (a path or an fsspec URL, :mod:`source`) and check its magic bytes.

    Raises:
        RecordingError: It is missing, unreadable, or not MCAP.
    """
    fh = source.open_binary(path)
    if fh.read(8) != MAGIC:
        fh.close()
        raise RecordingError(
            f"{path} is not an MCAP file (bad magic bytes); pass a recording made by `softik record`"
        )
    return fh


def read_chunk(fh: IO[bytes], offset: int) -> Chunk:
    """The chunk record at byte ``offset`` of an open recording."""
    fh.seek(offset + 9)
    return Chunk.read(ReadDataStream(fh))


def chunk_records(chunk: Chunk) -> list[Any] | None:
    """The records inside a chunk, or None when it fails its CRC or does not decompress."""
    try:
        return breakup_chunk(chunk, validate_crc=True)
    except Exception:  # noqa: BLE001  (zstd, CRC and parse errors all mean: this chunk is damaged)
        return None


def _scan(fh: IO[bytes], size: int) -> tuple[list[ChunkRef], list[Metadata], list[Any], list[str]]:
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


class _NoSummary(Exception):
    """The recording has no summary section (it was cut short)."""


class _DamagedSummary(Exception):
    """The summary section fails its CRC, or points outside the file or at the wrong record."""


_FOOTER = struct.Struct("<BQQQI")  # opcode, length, summary_start, summary_offset_start, crc


def _check_summary_crc(fh: IO[bytes], size: int) -> None:
    """Raise _NoSummary without a summary, _DamagedSummary when its CRC does not match."""
    if size < 8 + _FOOTER.size + 8:
        raise _NoSummary
    fh.seek(size - 8 - _FOOTER.size)
    opcode, _, start, _, crc = _FOOTER.unpack(fh.read(_FOOTER.size))
    if opcode != Opcode.FOOTER or start == 0:
        raise _NoSummary
    if not 8 <= start < size - 8 - _FOOTER.size:
        raise _DamagedSummary(f"it starts at byte {start}, outside the file")
    if crc:
        fh.seek(start)
        if zlib.crc32(fh.read(size - 8 - 4 - start)) != crc:
            raise _DamagedSummary("its CRC does not match")


def _check_chunk_index(fh: IO[bytes], size: int, offset: int, start: int, end: int) -> None:
    """Raise _DamagedSummary unless a chunk of times [start, end] sits at ``offset``."""
    if not 8 <= offset <= size - 9 - 16:
        raise _DamagedSummary(f"a chunk index points at byte {offset}, outside the file")
    fh.seek(offset)
    opcode, length = struct.unpack("<BQ", fh.read(9))
    times = struct.unpack("<QQ", fh.read(16))
    if opcode != Opcode.CHUNK or offset + 9 + length > size or times != (start, end):
        raise _DamagedSummary(f"a chunk index points at byte {offset}, which holds no such chunk")


def _from_summary(
    fh: IO[bytes], size: int, layout: Layout
) -> tuple[list[ChunkRef], dict[int, Any], dict[int, Any], list[Metadata], set[int]]:
    """Chunks, channels, schemas, metadata and the chunks to open, from an intact summary.

    Raises:
        _NoSummary: The file has none.
        _DamagedSummary: It fails its CRC, or is inconsistent with the data section.
    """
    _check_summary_crc(fh, size)
    try:
        fh.seek(0)
        summary = SeekingReader(fh).get_summary()
        if summary is None or not summary.chunk_indexes:
            raise _NoSummary
        for c in summary.chunk_indexes:
            _check_chunk_index(
                fh, size, c.chunk_start_offset, c.message_start_time, c.message_end_time
            )
        fh.seek(0)
        metas = list(SeekingReader(fh).iter_metadata())
    except (_NoSummary, _DamagedSummary):
        raise
    except Exception as e:  # noqa: BLE001 - whatever a damaged summary makes the reader raise
        raise _DamagedSummary(f"{type(e).__name__}: {e}") from e
    channels = dict(summary.channels)
    chunks = sorted(
        (
            ChunkRef(c.chunk_start_offset, c.message_start_time, c.message_end_time)
            for c in summary.chunk_indexes
        ),
        key=lambda c: c.offset,
    )
    wanted = {
        c.chunk_start_offset
        for c in summary.chunk_indexes
        if any(
            channels[i].topic == layout.events
            or (layout.camera_of(channels[i].topic) or ("", ""))[1] == "info"
            for i in c.message_index_offsets
            if i in channels
        )
    }
    return chunks, channels, dict(summary.schemas), metas, wanted


def index_recording(path: str | os.PathLike[str], layout: Layout | None = None) -> RecordingIndex:
    """Index a recording: chunks, complete samples, cameras, calibrations and metadata.

    Raises:
        RecordingError: The file is missing, not MCAP, or holds no sample or camera topics.
        ExtractError: A camera stream has an encoding extraction cannot read.
    """
    layout = layout or Layout()
    size = source.size(path)
    with open_recording(path) as fh:
        notes: list[str] = []
        try:
            chunks, channels, schemas, metas, wanted_chunks = _from_summary(fh, size, layout)
        except _NoSummary:  # cut short: nothing to warn about, the scan finds what is there
            chunks = []
        except _DamagedSummary as e:
            notes.append(f"the summary section is damaged ({e}); the data section was read instead")
            chunks = []
        if not chunks:
            chunks, metas, defs, scan_notes = _scan(fh, size)
            notes += scan_notes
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
            records = chunk_records(read_chunk(fh, ref.offset))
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
                        events.append(read_event(rec.data, rec.log_time))
                    else:
                        cam = layout.camera_of(topic)
                        if cam and cam[1] == "info" and cam[0] not in infos:
                            schema = schemas.get(channels[rec.channel_id].schema_id)
                            infos[cam[0]] = read_calibration(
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
            check_image_channel(schema, enc, topic)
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
    scales = depth_scales(metadata, cameras)
    planned = planned_samples(metadata)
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
