"""What a softik recording holds: topics, schemas and message encodings (layout version 1).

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
metadata record ``softik.recording`` describes the rig, the plan and the parameters. Image
encode/decode helpers live here so that ``extract`` decodes exactly what ``record`` encoded.
"""

from __future__ import annotations

import json
from typing import Any

import cv2
import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf.timestamp_pb2 import Timestamp
from mcap_protobuf.schema import build_file_descriptor_set

from pipeline.errors import ConfigError, RecordingError

__all__ = [
    "LAYOUT_VERSION",
    "METADATA_NAME",
    "SAMPLE_TOPIC",
    "COMMAND_TOPIC",
    "STATE_TOPIC",
    "COLOR_FORMATS",
    "DEPTH_FORMATS",
    "JSON_SCHEMAS",
    "color_topic",
    "depth_topic",
    "info_topic",
    "frame_id",
    "channel_specs",
    "encode_color",
    "encode_depth",
    "calibration",
    "decode_image",
    "json_message",
]

LAYOUT_VERSION = 1
METADATA_NAME = "softik.recording"
SAMPLE_TOPIC = "/softik/sample"
COMMAND_TOPIC = "/softik/motors/command"
STATE_TOPIC = "/softik/motors/state"
COLOR_FORMATS = ("jpeg", "png", "raw")
DEPTH_FORMATS = ("png", "raw")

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


def color_topic(cam: int) -> str:
    """Colour images of camera ``cam``."""
    return f"/cam{cam}/color/image_raw"


def depth_topic(cam: int) -> str:
    """Depth aligned to colour, of camera ``cam``."""
    return f"/cam{cam}/aligned_depth_to_color/image_raw"


def info_topic(cam: int) -> str:
    """Colour calibration of camera ``cam``."""
    return f"/cam{cam}/color/camera_info"


def frame_id(cam: int) -> str:
    """The optical frame the images and calibration refer to (RealSense ROS naming)."""
    return f"cam{cam}_color_optical_frame"


def _proto_schema(cls: Any) -> tuple[str, str, bytes]:
    return cls.DESCRIPTOR.full_name, "protobuf", build_file_descriptor_set(cls).SerializeToString()


def channel_specs(
    cameras: int, color_format: str, depth_format: str
) -> list[tuple[str, str, str, str, bytes]]:
    """Every channel of a recording in registration order: (topic, message encoding, schema name, schema encoding, schema data)."""
    if color_format not in COLOR_FORMATS or depth_format not in DEPTH_FORMATS:
        raise ConfigError(
            f"[record] color_format must be in {COLOR_FORMATS} and depth_format in {DEPTH_FORMATS}"
        )
    out = []
    for topic, schema in JSON_SCHEMAS.items():
        out.append(
            (
                topic,
                "json",
                schema["title"],
                "jsonschema",
                json.dumps(schema, sort_keys=True).encode(),
            )
        )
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


def json_message(obj: dict[str, Any]) -> bytes:
    """The bytes of a JSON channel message (sorted keys, compact)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()


def _stamp(t_ns: int) -> Timestamp:
    return Timestamp(seconds=t_ns // 1_000_000_000, nanos=t_ns % 1_000_000_000)


def _raw_image(image: np.ndarray, cam: int, t_ns: int, encoding: str) -> bytes:
    """A ``foxglove.RawImage`` of a C-contiguous image, shape (H, W) or (H, W, C)."""
    h, w = image.shape[:2]
    return RawImage(
        timestamp=_stamp(t_ns),
        frame_id=frame_id(cam),
        width=w,
        height=h,
        encoding=encoding,
        step=image.strides[0],
        data=image.tobytes(),
    ).SerializeToString()


def encode_color(rgb: np.ndarray, cam: int, t_ns: int, fmt: str, jpeg_quality: int = 95) -> bytes:
    """Serialise a colour image (uint8 RGB, shape (H, W, 3)) as a Foxglove image message."""
    if fmt == "raw":
        return _raw_image(np.ascontiguousarray(rgb), cam, t_ns, "rgb8")
    bgr = cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR)
    params = (
        [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality]
        if fmt == "jpeg"
        else [cv2.IMWRITE_PNG_COMPRESSION, 1]
    )
    ok, buf = cv2.imencode(".jpg" if fmt == "jpeg" else ".png", bgr, params)
    if not ok:
        raise RecordingError(f"OpenCV could not encode a {fmt} colour image of camera {cam}")
    return CompressedImage(
        timestamp=_stamp(t_ns), frame_id=frame_id(cam), data=buf.tobytes(), format=fmt
    ).SerializeToString()


def encode_depth(depth: np.ndarray, cam: int, t_ns: int, fmt: str) -> bytes:
    """Serialise an aligned depth image (uint16, shape (H, W)) losslessly."""
    if fmt == "raw":
        return _raw_image(np.ascontiguousarray(depth, dtype="<u2"), cam, t_ns, "16UC1")
    ok, buf = cv2.imencode(".png", depth, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise RecordingError(f"OpenCV could not encode a 16-bit png depth image of camera {cam}")
    return CompressedImage(
        timestamp=_stamp(t_ns), frame_id=frame_id(cam), data=buf.tobytes(), format="png"
    ).SerializeToString()


def calibration(intrinsics: Any, cam: int, t_ns: int) -> bytes:
    """A ``foxglove.CameraCalibration`` from RealSense-style intrinsics (fx, fy, ppx, ppy, model, coeffs).

    Brown-Conrady (and no distortion) is ROS's ``plumb_bob`` with the same five coefficients; the
    other RealSense models keep their RealSense name.
    """
    i = intrinsics
    model = "plumb_bob" if i.model in ("none", "brown_conrady") else i.model
    k = [i.fx, 0.0, i.ppx, 0.0, i.fy, i.ppy, 0.0, 0.0, 1.0]
    p = [i.fx, 0.0, i.ppx, 0.0, 0.0, i.fy, i.ppy, 0.0, 0.0, 0.0, 1.0, 0.0]
    return CameraCalibration(
        timestamp=_stamp(t_ns),
        frame_id=frame_id(cam),
        width=i.width,
        height=i.height,
        distortion_model=model,
        D=[float(c) for c in i.coeffs],
        K=k,
        R=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        P=p,
    ).SerializeToString()


def decode_image(schema_name: str, data: bytes) -> np.ndarray:
    """Decode an image message of a softik recording.

    Returns:
        Colour as uint8 RGB, shape (H, W, 3), or depth as uint16, shape (H, W).

    Raises:
        RecordingError: An unknown schema, format or encoding.
    """
    if schema_name == "foxglove.RawImage":
        msg = RawImage.FromString(data)
        if msg.encoding == "16UC1":
            return (
                np.frombuffer(msg.data, dtype="<u2")
                .reshape(msg.height, msg.width)
                .astype(np.uint16)
            )
        if msg.encoding == "rgb8":
            return np.frombuffer(msg.data, dtype=np.uint8).reshape(msg.height, msg.width, 3).copy()
        raise RecordingError(
            f"RawImage encoding {msg.encoding!r} not supported; expected 16UC1 or rgb8"
        )
    if schema_name == "foxglove.CompressedImage":
        msg = CompressedImage.FromString(data)
        if msg.format not in ("png", "jpeg"):
            raise RecordingError(
                f"CompressedImage format {msg.format!r} not supported; expected png or jpeg"
            )
        img = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise RecordingError(
                f"a {msg.format} image in the recording does not decode (damaged data)"
            )
        return cv2.cvtColor(img, cv2.COLOR_BGR2RGB) if img.ndim == 3 else img
    raise RecordingError(
        f"schema {schema_name!r} is not an image; expected foxglove.RawImage or foxglove.CompressedImage"
    )
