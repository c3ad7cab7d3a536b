"""Crash-safe recording: one finished MCAP segment per sample, merged into the final file.

An MCAP file ends in a summary and footer, so it cannot be appended to. While a recording runs,
every finished sample is written as its own small MCAP file, ``NAME.mcap.parts/sample-KKKKKK.mcap``
(uncompressed, CRCs on), through a temporary file that is renamed into place: a part either
exists whole or not at all. SIGKILL at any moment loses at most the sample in progress (its
temporary file is removed on the next run). ``manifest.json`` in the folder records what the
parts belong to; a run with the same manifest resumes after the parts that exist. When every
sample is there, :func:`merge` copies the parts' messages in sample order into ``NAME.mcap``
(chunked, zstd, CRCs; :mod:`pipeline.recording.writer`), written atomically, and the folder is removed (a merge killed midway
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
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from pipeline._io import atomic_path, atomic_write_text, canonical_json
from pipeline.errors import RecordingError
from pipeline.recording import Channels, Message, read_messages, write_mcap

__all__ = ["Parts", "merge"]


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
            *self.folder.glob(".design.*.tmp"),  # an adaptive plan's interim merge and table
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
    into: Path | None = None,
) -> None:
    """Merge segments 0..samples-1 into ``parts.out`` (read-only after), atomically.

    ``into`` writes the merge there instead and leaves it writable: an interim recording of
    the samples so far (an adaptive plan extracts it, :mod:`pipeline.record.design`).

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
                yield from read_messages(parts.path(k), topics)
            except RecordingError:
                parts.path(k).unlink()
                raise
            if progress:
                progress(k)

    try:
        with atomic_path(into or parts.out) as tmp, open(tmp, "wb") as fh:
            write_mcap(
                fh, channels, stream(), metadata, compressed=into is None, chunk_size=chunk_size
            )
    except RecordingError as e:
        raise RecordingError(
            f"{e}; it was removed: run the same command again to record it anew"
        ) from e
    if into is not None:
        return
    with contextlib.suppress(OSError):
        os.chmod(parts.out, 0o444)  # raw recordings are immutable
