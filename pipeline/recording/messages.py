"""Non-image messages of a softik recording: JSON sample events and motor logs, camera calibrations.

The JSON channels (schemas in :mod:`.layout`) carry compact JSON with sorted keys. A camera's
calibration is a ``foxglove.CameraCalibration`` built from RealSense-style intrinsics; ROS's
``plumb_bob`` is RealSense's ``brown_conrady`` (OpenCV's five coefficients), the other RealSense
models keep their names.
"""

from __future__ import annotations

import json
from typing import Any

from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration

from pipeline.cameras.camera import DISTORTION_MODELS, Intrinsics
from pipeline.errors import ExtractError, RecordingError
from pipeline.recording.images import stamp
from pipeline.recording.layout import CAMERA_CALIBRATION, frame_id

__all__ = ["json_message", "read_event", "calibration", "read_calibration"]


def json_message(obj: dict[str, Any]) -> bytes:
    """The bytes of a JSON channel message (sorted keys, compact)."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":")).encode()


def read_event(data: bytes, log_time: int) -> dict[str, Any]:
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
        timestamp=stamp(t_ns),
        frame_id=frame_id(cam),
        width=i.width,
        height=i.height,
        distortion_model=model,
        D=[float(c) for c in i.coeffs],
        K=k,
        R=[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        P=p,
    ).SerializeToString()


def read_calibration(schema: str, encoding: str, data: bytes, topic: str) -> Intrinsics:
    """The colour intrinsics from a ``foxglove.CameraCalibration`` message.

    ROS's ``plumb_bob`` is RealSense's ``brown_conrady`` (OpenCV's five coefficients); the other
    RealSense models keep their names.

    Raises:
        ExtractError: The channel is not a protobuf CameraCalibration, or the model is unknown.
    """
    if schema != CAMERA_CALIBRATION or encoding != "protobuf":
        raise ExtractError(
            f"topic {topic!r} carries {schema!r} ({encoding}); expected protobuf {CAMERA_CALIBRATION}"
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
