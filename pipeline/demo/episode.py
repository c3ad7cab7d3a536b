"""A strike episode as MCAP: the recording layout's topics plus the demo's own, for Foxglove.

The camera, motor-command and motor-state channels are those of a softik recording
(:mod:`pipeline.recording.layout`: foxglove ``CompressedImage``/``CameraCalibration`` per camera,
JSON motor messages), so an episode opens in Foxglove like a recording. The demo adds JSON
channels, a ball detection and a strike result per ball (topics and schemas:
:data:`pipeline.recording.layout.DEMO_SCHEMAS`).

Per ball, in log order: command home, state, frames (ball placed), detection, command, state,
frames (after the strike), result. Log times follow a fixed schedule (one ball every 10 s of
episode time), so the same seeds give the same file. Written with the record stage's MCAP
writer (:func:`pipeline.recording.writer.write_mcap`), atomically.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from pipeline._io import atomic_path, canonical_json
from pipeline.recording import layout
from pipeline.recording.images import encode_color, encode_depth
from pipeline.recording.layout import BALL_TOPIC, EPISODE_METADATA_NAME, STRIKE_TOPIC
from pipeline.recording.messages import calibration, json_message
from pipeline.recording.writer import Message, write_mcap

__all__ = ["BALL_TOPIC", "STRIKE_TOPIC", "Episode"]

_SLOT_NS = 10_000_000_000  # episode time per ball
_STEP_NS = 1_000_000_000  # between the phases of one ball


class Episode:
    """Collects an episode's messages and writes them as one MCAP file.

    Args:
        cameras: Number of cameras.
        color_format: ``jpeg``, ``png`` or ``raw`` (as ``[record] color_format``).
        jpeg_quality: JPEG quality.
    """

    def __init__(self, cameras: int, color_format: str = "jpeg", jpeg_quality: int = 95) -> None:
        self.channels = layout.episode_channel_specs(cameras, color_format)
        self._index = {c[0]: i for i, c in enumerate(self.channels)}
        self._seq: dict[int, int] = {}
        self.messages: list[Message] = []
        self.color_format, self.jpeg_quality = color_format, jpeg_quality

    def _add(self, topic: str, t_ns: int, data: bytes) -> None:
        ch = self._index[topic]
        seq = self._seq.get(ch, 0)
        self._seq[ch] = seq + 1
        self.messages.append(Message(ch, t_ns, seq, data))

    @staticmethod
    def time(ball: int, phase: int) -> int:
        """Log time [ns] of phase ``phase`` of ball ``ball``."""
        return ball * _SLOT_NS + phase * _STEP_NS

    def command(
        self, t_ns: int, ball: int, target: Sequence[int], positions: Sequence[int]
    ) -> None:
        """A motor command and the settled state the board reported."""
        target, positions = [int(v) for v in target], [int(v) for v in positions]
        self._add(layout.COMMAND_TOPIC, t_ns, json_message({"sample": ball, "target": target}))
        self._add(
            layout.STATE_TOPIC,
            t_ns + 1,
            json_message({"sample": ball, "positions": positions, "moving": False}),
        )

    def frames(self, t_ns: int, frames: Sequence[Any]) -> None:
        """One frame per camera (colour, depth, calibration)."""
        for i, f in enumerate(frames):
            self._add(
                layout.color_topic(i),
                t_ns,
                encode_color(f.color, i, t_ns, self.color_format, self.jpeg_quality),
            )
            self._add(layout.depth_topic(i), t_ns, encode_depth(f.depth, i, t_ns, "png"))
            self._add(layout.info_topic(i), t_ns, calibration(f.intrinsics, i, t_ns))

    def event(self, topic: str, t_ns: int, obj: dict[str, Any]) -> None:
        """A demo message on ``topic`` (:data:`BALL_TOPIC` or :data:`STRIKE_TOPIC`)."""
        self._add(topic, t_ns, json_message(obj))

    def write(self, path: str | Path, metadata: dict[str, Any]) -> None:
        """Write the episode to ``path`` (atomically) with its metadata record (``EPISODE_METADATA_NAME``)."""
        meta = {
            EPISODE_METADATA_NAME: {
                k: v if isinstance(v, str) else canonical_json(v) for k, v in metadata.items()
            }
        }
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            write_mcap(fh, self.channels, sorted(self.messages, key=lambda m: m.log_time), meta)
