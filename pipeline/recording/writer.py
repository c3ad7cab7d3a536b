"""Writing a softik MCAP: channels, metadata and messages in order; and re-reading a written stream.

The writer is ``mcap``'s own (https://github.com/foxglove/mcap, ``python/mcap``), with CRCs on
and zstd-compressed chunks (or none, for the per-sample segments ``record`` merges). Channels
come from :func:`pipeline.recording.layout.channel_specs`, metadata from
:func:`pipeline.recording.metadata.metadata_record`.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader
from mcap.writer import CompressionType, Writer

from pipeline import __version__
from pipeline.errors import RecordingError
from pipeline.recording.layout import Channels

__all__ = ["LIBRARY", "Message", "write_mcap", "read_messages"]

LIBRARY = f"softik {__version__}"
"""The library name written in a recording's header."""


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


def read_messages(path: Path, topics: dict[str, int]) -> Iterator[Message]:
    """Every message of a written file, in file order, on the channels of ``topics`` (topic -> index).

    Raises:
        RecordingError: The file is damaged (bad CRC, cut short) or holds an unknown topic.
    """
    with open(path, "rb") as fh:
        try:
            for _, channel, msg in NonSeekingReader(fh, validate_crcs=True).iter_messages(
                log_time_order=False
            ):
                yield Message(topics[channel.topic], msg.log_time, msg.sequence, msg.data)
        except (McapError, KeyError, ValueError, EOFError) as e:
            raise RecordingError(f"segment {path} is damaged ({type(e).__name__}: {e})") from e
