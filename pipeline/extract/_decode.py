"""Decoding of recording messages: Foxglove images and calibrations, sample events, metadata.

Images arrive as ``foxglove.RawImage`` (colour ``rgb8``/``bgr8``/``mono8``, depth ``16UC1``/
``mono16``) or ``foxglove.CompressedImage`` (colour ``jpeg``/``png``, depth 16-bit ``png``),
protobuf-encoded. Anything else is refused with an :class:`~pipeline.errors.ExtractError`
naming the topic and what was expected.
"""

from __future__ import annotations

import json
from typing import Any

import cv2
import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage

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
_COLOR_RAW = {"rgb8": 3, "bgr8": 3, "mono8": 1}
_DEPTH_RAW = ("16UC1", "mono16")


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
    """Decode one image message.

    Args:
        schema: Schema name of the channel.
        data: Serialised message.
        kind: ``color`` (returns RGB uint8 (H, W, 3)) or ``depth`` (returns uint16 (H, W)).
        topic: Topic, for error messages.

    Raises:
        ExtractError: The pixel encoding or compressed format is not one extraction reads.
    """
    try:
        if schema == _RAW:
            msg = RawImage.FromString(data)
            return _raw(msg, kind, topic)
        msg = CompressedImage.FromString(data)
    except Exception as e:  # noqa: BLE001  (protobuf DecodeError and friends)
        raise ExtractError(f"topic {topic!r}: message does not parse as {schema} ({e})") from e
    fmt = msg.format.lower()
    if kind == "color" and fmt not in ("jpeg", "jpg", "png"):
        raise ExtractError(
            f"topic {topic!r}: compressed colour format {msg.format!r}; expected jpeg or png"
        )
    if kind == "depth" and fmt != "png":
        raise ExtractError(
            f"topic {topic!r}: compressed depth format {msg.format!r}; expected lossless 16-bit png"
        )
    img = cv2.imdecode(np.frombuffer(msg.data, dtype=np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ExtractError(f"topic {topic!r}: {fmt} image does not decode")
    if kind == "depth":
        if img.dtype != np.uint16 or img.ndim != 2:
            raise ExtractError(
                f"topic {topic!r}: depth png is {img.dtype} with shape {img.shape}; expected 16-bit single channel"
            )
        return img
    if img.ndim == 2:
        return np.repeat(img[:, :, None], 3, axis=2)
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def _raw(msg: RawImage, kind: str, topic: str) -> np.ndarray:
    h, w, step = msg.height, msg.width, msg.step
    if kind == "depth":
        if msg.encoding not in _DEPTH_RAW:
            raise ExtractError(
                f"topic {topic!r}: depth encoding {msg.encoding!r}; expected one of {list(_DEPTH_RAW)}"
            )
        buf = np.frombuffer(msg.data, dtype="<u2")
        return buf.reshape(h, step // 2)[:, :w]
    if msg.encoding not in _COLOR_RAW:
        raise ExtractError(
            f"topic {topic!r}: colour encoding {msg.encoding!r}; expected one of {list(_COLOR_RAW)}"
        )
    ch = _COLOR_RAW[msg.encoding]
    img = np.frombuffer(msg.data, dtype=np.uint8).reshape(h, step)[:, : w * ch].reshape(h, w, ch)
    if ch == 1:
        return np.repeat(img, 3, axis=2)
    return img[:, :, ::-1] if msg.encoding == "bgr8" else img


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
