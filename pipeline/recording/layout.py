"""What a softik recording holds: magic bytes, topics, schemas and metadata name (layout version 1).

Names follow the RealSense ROS wrapper, so the file opens in Foxglove as a RealSense bag would:

============================================  ===========================  ============
topic                                          schema                       encoding
============================================  ===========================  ============
``/camI/color/image_raw``                      ``foxglove.CompressedImage``  protobuf
                                               (jpeg/png) or ``RawImage``
``/camI/aligned_depth_to_color/image_raw``     ``foxglove.CompressedImage``  protobuf
                                               (16-bit png) or ``RawImage``
                                               (``16UC1``)
``/camI/color/camera_info``                    ``foxglove.CameraCalibration``  protobuf
``/softik/sample``                             ``softik.SampleEvent``        json
``/softik/motors/command``                     ``softik.MotorCommand``       json
``/softik/motors/state``                       ``softik.MotorState``         json
============================================  ===========================  ============

Per sample, in this order: a ``start`` event, the motor command, the settled motor state, F
frames per camera (colour, depth, calibration, camera by camera), an ``end`` event. The
metadata record ``softik.recording`` describes the rig, the plan and the parameters
(:mod:`.metadata`). A strike demo episode (:mod:`pipeline.demo.episode`) has the same channels
plus two JSON ones, and the metadata record ``softik.strike``:

================================  =========================  ========================================
topic                             schema                     per ball
================================  =========================  ========================================
``/softik/demo/ball``             ``softik.BallDetection``   detected centre [m], fit RMS [mm],
                                                             blob centroid per camera [px]
``/softik/demo/strike``           ``softik.StrikeResult``    goal, command, positions, tip, ball
                                                             truth, miss [mm], hit
================================  =========================  ========================================

The messages' bytes are made and read by :mod:`.images` and :mod:`.messages`,
so that ``extract`` decodes exactly what ``record`` encoded. This module is the only place that
spells a topic, a schema name or the file's magic bytes.

Reference: the MCAP specification, https://mcap.dev/spec (magic: byte 0x89, ``MCAP0``, CR, LF).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from mcap_protobuf.schema import build_file_descriptor_set

from pipeline.errors import ConfigError

__all__ = [
    "LAYOUT_VERSION",
    "MAGIC",
    "METADATA_NAME",
    "SAMPLE_TOPIC",
    "COMMAND_TOPIC",
    "STATE_TOPIC",
    "RAW_IMAGE",
    "COMPRESSED_IMAGE",
    "CAMERA_CALIBRATION",
    "COLOR_FORMATS",
    "DEPTH_FORMATS",
    "JSON_SCHEMAS",
    "DEMO_SCHEMAS",
    "BALL_TOPIC",
    "STRIKE_TOPIC",
    "EPISODE_METADATA_NAME",
    "episode_channel_specs",
    "Channels",
    "Layout",
    "camera_name",
    "color_topic",
    "depth_topic",
    "info_topic",
    "frame_id",
    "channel_specs",
]

LAYOUT_VERSION = 1
MAGIC = b"\x89MCAP0\r\n"
"""The eight bytes an MCAP file starts (and ends) with."""
METADATA_NAME = "softik.recording"
SAMPLE_TOPIC = "/softik/sample"
COMMAND_TOPIC = "/softik/motors/command"
STATE_TOPIC = "/softik/motors/state"
RAW_IMAGE = RawImage.DESCRIPTOR.full_name  # "foxglove.RawImage"
COMPRESSED_IMAGE = CompressedImage.DESCRIPTOR.full_name  # "foxglove.CompressedImage"
CAMERA_CALIBRATION = CameraCalibration.DESCRIPTOR.full_name  # "foxglove.CameraCalibration"
COLOR_FORMATS = ("jpeg", "png", "raw")
DEPTH_FORMATS = ("png", "raw")

Channels = list[tuple[str, str, str, str, bytes]]
"""Channels in registration order: (topic, message encoding, schema name, schema encoding, schema data)."""

_ALPHA = {"type": "array", "items": {"type": "integer"}, "description": "motor positions [steps]"}
JSON_SCHEMAS: dict[str, dict[str, Any]] = {
    SAMPLE_TOPIC: {
        "title": "softik.SampleEvent",
        "type": "object",
        "properties": {
            "event": {"enum": ["start", "end"]},
            "sample": {"type": "integer", "description": "index in the plan, 0-based"},
            "alpha": _ALPHA,
            "split": {"enum": ["grid", "random"]},
            "frames": {"type": "integer", "description": "frames per camera in this sample"},
        },
        "required": ["event", "sample", "alpha", "split", "frames"],
    },
    COMMAND_TOPIC: {
        "title": "softik.MotorCommand",
        "type": "object",
        "properties": {"sample": {"type": "integer"}, "target": _ALPHA},
        "required": ["sample", "target"],
    },
    STATE_TOPIC: {
        "title": "softik.MotorState",
        "type": "object",
        "properties": {
            "sample": {"type": "integer"},
            "positions": _ALPHA,
            "moving": {"type": "boolean"},
        },
        "required": ["sample", "positions", "moving"],
    },
}

# The strike demo's episodes (pipeline.demo.episode): a recording's channels plus these.
BALL_TOPIC = "/softik/demo/ball"
STRIKE_TOPIC = "/softik/demo/strike"
EPISODE_METADATA_NAME = "softik.strike"
_XYZ = {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3}
DEMO_SCHEMAS: dict[str, dict[str, Any]] = {
    BALL_TOPIC: {
        "title": "softik.BallDetection",
        "type": "object",
        "properties": {
            "ball": {"type": "integer"},
            "center": {**_XYZ, "description": "detected centre [m], cube frame"},
            "rms_mm": {"type": "number"},
            "pixels": {"type": "array", "description": "blob centroid (u, v) per camera [px]"},
        },
    },
    STRIKE_TOPIC: {
        "title": "softik.StrikeResult",
        "type": "object",
        "properties": {
            "ball": {"type": "integer"},
            "goal": {**_XYZ, "description": "tip goal [m]"},
            "alpha": {"type": "array", "description": "command [steps]"},
            "tip": {**_XYZ, "description": "tip marker reached [m] (simulator)"},
            "ball_center": {**_XYZ, "description": "true ball centre [m] (simulator)"},
            "miss_mm": {"type": "number", "description": "tip to ball surface [mm]"},
            "hit": {"type": "boolean"},
        },
    },
}


@dataclass(frozen=True)
class Layout:
    """Topic names of a recording (RealSense ROS naming), as templates a reader matches.

    Attributes:
        color: Colour topic template, ``{cam}`` replaced by ``cam0``, ``cam1``, ...
        depth: Aligned-depth topic template.
        info: Camera-calibration topic template.
        events: Topic of the JSON sample start/end events.
    """

    color: str = "/{cam}/color/image_raw"
    depth: str = "/{cam}/aligned_depth_to_color/image_raw"
    info: str = "/{cam}/color/camera_info"
    events: str = SAMPLE_TOPIC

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


_TOPICS = Layout()


def camera_name(cam: int) -> str:
    """The name of camera ``cam`` in topics and metadata: ``cam0``, ``cam1``, ..."""
    return f"cam{cam}"


def color_topic(cam: int) -> str:
    """Colour images of camera ``cam``."""
    return _TOPICS.color.format(cam=camera_name(cam))


def depth_topic(cam: int) -> str:
    """Depth aligned to colour, of camera ``cam``."""
    return _TOPICS.depth.format(cam=camera_name(cam))


def info_topic(cam: int) -> str:
    """Colour calibration of camera ``cam``."""
    return _TOPICS.info.format(cam=camera_name(cam))


def frame_id(cam: int) -> str:
    """The optical frame the images and calibration refer to (RealSense ROS naming)."""
    return f"{camera_name(cam)}_color_optical_frame"


def _proto_schema(cls: Any) -> tuple[str, str, bytes]:
    return cls.DESCRIPTOR.full_name, "protobuf", build_file_descriptor_set(cls).SerializeToString()


def _json_channel(topic: str, schema: dict[str, Any]) -> tuple[str, str, str, str, bytes]:
    return topic, "json", schema["title"], "jsonschema", json.dumps(schema, sort_keys=True).encode()


def channel_specs(cameras: int, color_format: str, depth_format: str) -> Channels:
    """Every channel of a recording in registration order: (topic, message encoding, schema name, schema encoding, schema data)."""
    if color_format not in COLOR_FORMATS or depth_format not in DEPTH_FORMATS:
        raise ConfigError(
            f"[record] color_format must be in {COLOR_FORMATS} and depth_format in {DEPTH_FORMATS}"
        )
    out = [_json_channel(topic, schema) for topic, schema in JSON_SCHEMAS.items()]
    for cam in range(cameras):
        color = RawImage if color_format == "raw" else CompressedImage
        depth = RawImage if depth_format == "raw" else CompressedImage
        for topic, cls in (
            (color_topic(cam), color),
            (depth_topic(cam), depth),
            (info_topic(cam), CameraCalibration),
        ):
            out.append((topic, "protobuf", *_proto_schema(cls)))
    return out


def episode_channel_specs(cameras: int, color_format: str) -> Channels:
    """The channels of a strike episode: a recording's (PNG depth), then :data:`DEMO_SCHEMAS`'."""
    out = channel_specs(cameras, color_format, "png")
    return out + [_json_channel(topic, schema) for topic, schema in DEMO_SCHEMAS.items()]
