"""Crash-safe recording: one finished MCAP segment per sample, merged into the final file.

An MCAP file ends in a summary and footer, so it cannot be appended to. While a recording runs,
every finished sample is written as its own small MCAP file, ``NAME.mcap.parts/sample-KKKKKK.mcap``
(uncompressed, CRCs on), through a temporary file that is renamed into place: a part either
exists whole or not at all. SIGKILL at any moment loses at most the sample in progress (its
temporary file is removed on the next run). ``manifest.json`` in the folder records what the
parts belong to; a run with the same manifest resumes after the parts that exist. When every
sample is there, :func:`merge` copies the parts' messages in sample order into ``NAME.mcap``
(chunked, zstd, CRCs), written atomically, and the folder is removed (a merge killed midway
leaves only its temporary file beside ``NAME.mcap``; the next run removes it and merges again).
The merged file depends
only on the parts' contents, never on when or in how many runs they were recorded.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader
from mcap.writer import CompressionType, Writer

from pipeline import __version__
from pipeline._io import atomic_path, atomic_write_text, canonical_json
from pipeline.errors import RecordingError

__all__ = ["Message", "Parts", "write_mcap", "merge", "LIBRARY"]

LIBRARY = f"softik {__version__}"
Channels = list[tuple[str, str, str, str, bytes]]


@dataclass(frozen=True)
class Message:
    """One message to log.

    Attributes:
        channel: Index into the channel list (the order of ``channel_specs``).
        log_time: Log time [ns] (simulation clock on the virtual rig).
        sequence: Per-channel sequence number.
        data: Serialised message.
    """

    channel: int
    log_time: int
    sequence: int
    data: bytes


def _register(writer: Writer, channels: Channels) -> list[int]:
    schema_ids: dict[str, int] = {}
    ids = []
    for topic, msg_encoding, schema_name, schema_encoding, schema_data in channels:
        if schema_name not in schema_ids:
            schema_ids[schema_name] = writer.register_schema(
                schema_name, schema_encoding, schema_data
            )
        ids.append(writer.register_channel(topic, msg_encoding, schema_ids[schema_name]))
    return ids


def write_mcap(
    fh: Any,
    channels: Channels,
    messages: Iterable[Message],
    metadata: dict[str, dict[str, str]] | None = None,
    compressed: bool = True,
    chunk_size: int = 4 << 20,
) -> None:
    """Write an MCAP stream: channels in order, the metadata records, then ``messages`` in order."""
    writer = Writer(
        fh,
        chunk_size=chunk_size,
        compression=CompressionType.ZSTD if compressed else CompressionType.NONE,
        enable_crcs=True,
        enable_data_crcs=True,
    )
    writer.start(profile="", library=LIBRARY)
    ids = _register(writer, channels)
    for name, data in (metadata or {}).items():
        writer.add_metadata(name, data)
    for m in messages:
        writer.add_message(
            ids[m.channel],
            log_time=m.log_time,
            data=m.data,
            publish_time=m.log_time,
            sequence=m.sequence,
        )
    writer.finish()


def _read_part(path: Path, topics: dict[str, int]) -> Iterator[Message]:
    with open(path, "rb") as fh:
        try:
            for _, channel, msg in NonSeekingReader(fh, validate_crcs=True).iter_messages(
                log_time_order=False
            ):
                yield Message(topics[channel.topic], msg.log_time, msg.sequence, msg.data)
        except (McapError, KeyError, ValueError, EOFError) as e:
            raise RecordingError(f"segment {path} is damaged ({type(e).__name__}: {e})") from e


class Parts:
    """The folder of finished per-sample segments beside a recording.

    Args:
        out: The final recording, ``NAME.mcap``; the folder is ``NAME.mcap.parts``.
    """

    def __init__(self, out: Path) -> None:
        self.out = Path(out)
        self.folder = self.out.with_name(self.out.name + ".parts")
        self._lock: int | None = None

    def path(self, sample: int) -> Path:
        """The segment of sample ``sample``."""
        return self.folder / f"sample-{sample:06d}.mcap"

    def exists(self) -> bool:
        """True if an unfinished recording left segments here."""
        return (self.folder / "manifest.json").is_file()

    def manifest(self) -> dict[str, Any] | None:
        """The manifest of the segments, or None without one."""
        try:
            return json.loads((self.folder / "manifest.json").read_text())
        except (FileNotFoundError, ValueError):
            return None

    def open(self, manifest: dict[str, Any]) -> set[int]:
        """Lock the folder for this run, write or check its manifest, drop torn temporaries.

        Returns:
            The samples already recorded.

        Raises:
            RecordingError: Another recorder holds the folder, or it belongs to another plan.
        """
        self.folder.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.folder / ".lock", os.O_CREAT | os.O_RDWR, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            raise RecordingError(
                f"another softik record is writing {self.folder}; wait for it or stop it"
            ) from None
        self._lock = fd
        have = self.manifest()
        if have is None:
            atomic_write_text(self.folder / "manifest.json", canonical_json(manifest) + "\n")
        elif have != json.loads(canonical_json(manifest)):
            self.close()
            raise RecordingError(
                f"{self.folder} holds an unfinished recording of other parameters; "
                "run with the parameters it was started with, or pass --force to discard it"
            )
        torn = [
            *self.folder.glob(".sample-*.tmp"),
            *self.out.parent.glob(f".{self.out.name}.*.tmp"),
        ]
        for tmp in torn:
            tmp.unlink()  # a sample, or a merge, torn by a crash
        return {int(p.stem.split("-")[1]) for p in self.folder.glob("sample-*.mcap")}

    def write(self, sample: int, channels: Channels, messages: list[Message]) -> None:
        """Write one sample's segment atomically."""
        with atomic_path(self.path(sample)) as tmp, open(tmp, "wb") as fh:
            write_mcap(fh, channels, messages, compressed=False, chunk_size=64 << 20)

    def close(self) -> None:
        """Release the lock."""
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None

    def remove(self) -> None:
        """Delete the folder (after a successful merge, or on ``--force``)."""
        self.close()
        shutil.rmtree(self.folder, ignore_errors=True)


def merge(
    parts: Parts,
    samples: int,
    channels: Channels,
    metadata: dict[str, dict[str, str]],
    chunk_size: int,
    progress: Callable[[int], None] | None = None,
) -> None:
    """Merge segments 0..samples-1 into ``parts.out``, atomically.

    Raises:
        RecordingError: A segment is missing or damaged (a damaged one is deleted, so the next
            run records that sample again).
    """
    topics = {c[0]: i for i, c in enumerate(channels)}
    missing = [k for k in range(samples) if not parts.path(k).is_file()]
    if missing:
        raise RecordingError(
            f"cannot merge {parts.out}: {len(missing)} samples missing from {parts.folder} (first {missing[0]})"
        )

    def stream() -> Iterator[Message]:
        for k in range(samples):
            try:
                yield from _read_part(parts.path(k), topics)
            except RecordingError:
                parts.path(k).unlink()
                raise
            if progress:
                progress(k)

    try:
        with atomic_path(parts.out) as tmp, open(tmp, "wb") as fh:
            write_mcap(fh, channels, stream(), metadata, compressed=True, chunk_size=chunk_size)
    except RecordingError as e:
        raise RecordingError(
            f"{e}; it was removed: run the same command again to record it anew"
        ) from e
    with contextlib.suppress(OSError):
        os.chmod(parts.out, 0o444)  # raw recordings are immutable
