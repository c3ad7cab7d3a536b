"""Decoding of recording messages: Foxglove images and calibrations, sample events, metadata.

Images arrive as ``foxglove.RawImage`` (colour ``rgb8``, depth ``16UC1``) or
``foxglove.CompressedImage`` (colour ``jpeg``/``png``, depth 16-bit ``png``), protobuf-encoded,
and are decoded by the recorder's own :func:`pipeline.record.layout.decode_image`, so extract
reads exactly what record wrote. Anything else is refused with an error naming the topic.
"""

from __future__ import annotations

import json
from typing import Any

import cv2
import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage

from pipeline.errors import ExtractError, RecordingError
from pipeline.rig.camera import DISTORTION_MODELS, Intrinsics

__all__ = [
    "check_image_channel",
    "image",
    "calibration",
    "event",
    "depth_scales",
    "planned_samples",
]

_RAW, _COMPRESSED, _CALIB = (
    "foxglove.RawImage",
    "foxglove.CompressedImage",
    "foxglove.CameraCalibration",
)


def check_image_channel(schema: str, encoding: str, topic: str) -> None:
    """Refuse an image channel extraction cannot decode.

    Raises:
        ExtractError: Not a protobuf Foxglove image.
    """
    if encoding != "protobuf" or schema not in (_RAW, _COMPRESSED):
        raise ExtractError(
            f"topic {topic!r} carries {schema or 'schemaless'!r} messages encoded as {encoding!r}; "
            f"expected protobuf {_RAW} or {_COMPRESSED}"
        )


def image(schema: str, data: bytes, kind: str, topic: str) -> np.ndarray:
    """Decode one image message with the recorder's own decoder (``pipeline.record.layout``).

    Args:
        schema: Schema name of the channel.
        data: Serialised message.
        kind: ``color`` (RGB uint8 (H, W, 3)), ``grey`` (a colour topic decoded to uint8
            (H, W): a JPEG's luma plane directly, which is faster) or ``depth`` (uint16 (H, W)).
        topic: Topic, for error messages.

    Raises:
        RecordingError: The pixel encoding or compressed format is not one softik writes.
        ExtractError: The image is not what its topic should carry (e.g. 8-bit depth).
    """
    from pipeline.record.layout import decode_image

    if kind == "grey" and schema == _COMPRESSED:
        msg = CompressedImage.FromString(data)
        if msg.format in ("jpeg", "png"):
            img = cv2.imdecode(np.frombuffer(msg.data, np.uint8), cv2.IMREAD_GRAYSCALE)
            if img is None:
                raise RecordingError(
                    f"topic {topic!r}: a {msg.format} image does not decode (damaged data)"
                )
            return img
    try:
        img = decode_image(schema, data)
    except RecordingError as e:
        raise RecordingError(f"topic {topic!r}: {e}") from e
    except Exception as e:  # noqa: BLE001  (protobuf DecodeError and friends)
        raise ExtractError(f"topic {topic!r}: message does not parse as {schema} ({e})") from e
    if kind == "depth" and (img.dtype != np.uint16 or img.ndim != 2):
        raise ExtractError(
            f"topic {topic!r}: depth image is {img.dtype} with shape {img.shape}; expected 16-bit, one channel"
        )
    if kind == "grey" and img.ndim == 3 and img.dtype == np.uint8:
        return cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    if kind in ("color", "grey"):
        if img.ndim == 2 and img.dtype == np.uint8:
            return img if kind == "grey" else np.repeat(img[:, :, None], 3, axis=2)
        if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
            raise ExtractError(
                f"topic {topic!r}: colour image is {img.dtype} with shape {img.shape}; expected 8-bit RGB"
            )
    return img


def calibration(schema: str, encoding: str, data: bytes, topic: str) -> Intrinsics:
    """The colour intrinsics from a ``foxglove.CameraCalibration`` message.

    ROS's ``plumb_bob`` is RealSense's ``brown_conrady`` (OpenCV's five coefficients); the other
    RealSense models keep their names.

    Raises:
        ExtractError: The channel is not a protobuf CameraCalibration, or the model is unknown.
    """
    if schema != _CALIB or encoding != "protobuf":
        raise ExtractError(
            f"topic {topic!r} carries {schema!r} ({encoding}); expected protobuf {_CALIB}"
        )
    msg = CameraCalibration.FromString(data)
    coeffs = [float(c) for c in msg.D] + [0.0] * max(0, 5 - len(msg.D))
    model = msg.distortion_model or "none"
    if model in ("plumb_bob", "brown_conrady"):
        model = "brown_conrady" if any(coeffs) else "none"
    if model not in DISTORTION_MODELS or len(msg.D) > 5 or len(msg.K) != 9:
        raise ExtractError(
            f"topic {topic!r}: distortion model {msg.distortion_model!r} with {len(msg.D)} coefficients; "
            f"expected plumb_bob or one of {list(DISTORTION_MODELS)} with 5"
        )
    k = list(msg.K)
    try:
        return Intrinsics(msg.width, msg.height, k[0], k[4], k[2], k[5], model, tuple(coeffs[:5]))
    except ValueError as e:
        raise ExtractError(f"topic {topic!r}: {e}") from e


def event(data: bytes, log_time: int) -> dict[str, Any]:
    """A sample start/end event: ``event``, ``sample``, ``alpha``, ``split``, plus ``log_time`` [ns].

    Raises:
        RecordingError: The message is not a JSON object with those keys.
    """
    try:
        ev = json.loads(data)
        out = {"event": str(ev["event"]), "sample": int(ev["sample"]), "log_time": int(log_time)}
        if out["event"] == "start":
            out["alpha"] = [float(a) for a in ev["alpha"]]
            out["split"] = str(ev.get("split", "grid"))
        return out
    except (ValueError, KeyError, TypeError) as e:
        raise RecordingError(
            f"sample event at log time {log_time} ns is not JSON with event/sample/alpha ({e})"
        ) from e


def depth_scales(metadata: dict[str, Any], cameras: tuple[str, ...]) -> dict[str, float]:
    """Metres per depth unit for each camera, from the recording's metadata.

    Raises:
        RecordingError: A camera has no depth scale in the metadata.
    """
    found: dict[str, float] = {}
    for record in metadata.values():
        scales = record.get("depth_scales") if isinstance(record, dict) else None
        if isinstance(scales, str):
            scales = json.loads(scales)
        if isinstance(scales, dict):
            found.update({str(k): float(v) for k, v in scales.items()})
    missing = [c for c in cameras if c not in found]
    if missing:
        raise RecordingError(
            f"recording metadata has no depth scale for cameras {missing} (key 'depth_scales'); it was not written by softik record"
        )
    return found


def planned_samples(metadata: dict[str, Any]) -> int:
    """The number of samples the recording's plan holds, or -1 if the metadata does not say."""
    for record in metadata.values():
        plan = record.get("plan") if isinstance(record, dict) else None
        if isinstance(plan, dict) and "samples" in plan:
            try:
                return int(plan["samples"])
            except (TypeError, ValueError):
                return -1
    return -1
