"""Image messages of a softik recording: encoding what ``record`` writes, decoding what ``extract`` reads.

Colour is ``foxglove.CompressedImage`` (``jpeg`` or ``png``) or ``foxglove.RawImage`` (``rgb8``);
depth is ``foxglove.CompressedImage`` (16-bit ``png``, lossless) or ``foxglove.RawImage``
(``16UC1``), all protobuf-encoded ([record] color_format / depth_format). Both ends use this
module, so extract decodes exactly what record encoded; anything else is refused with an error
naming the topic. Foxglove schemas: https://docs.foxglove.dev/docs/visualization/message-schemas.
"""

from __future__ import annotations

import cv2
import numpy as np
from foxglove_schemas_protobuf.CompressedImage_pb2 import CompressedImage
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from google.protobuf.timestamp_pb2 import Timestamp

from pipeline.errors import ExtractError, RecordingError
from pipeline.recording.layout import COMPRESSED_IMAGE, RAW_IMAGE, frame_id

__all__ = [
    "stamp",
    "encode_color",
    "encode_depth",
    "decode_image",
    "check_image_channel",
    "image",
]


def stamp(t_ns: int) -> Timestamp:
    """A protobuf timestamp of ``t_ns`` [ns]."""
    return Timestamp(seconds=t_ns // 1_000_000_000, nanos=t_ns % 1_000_000_000)


def _raw_image(image: np.ndarray, cam: int, t_ns: int, encoding: str) -> bytes:
    """A ``foxglove.RawImage`` of a C-contiguous image, shape (H, W) or (H, W, C)."""
    h, w = image.shape[:2]
    return RawImage(
        timestamp=stamp(t_ns),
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
        timestamp=stamp(t_ns), frame_id=frame_id(cam), data=buf.tobytes(), format=fmt
    ).SerializeToString()


def encode_depth(depth: np.ndarray, cam: int, t_ns: int, fmt: str) -> bytes:
    """Serialise an aligned depth image (uint16, shape (H, W)) losslessly."""
    if fmt == "raw":
        return _raw_image(np.ascontiguousarray(depth, dtype="<u2"), cam, t_ns, "16UC1")
    ok, buf = cv2.imencode(".png", depth, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise RecordingError(f"OpenCV could not encode a 16-bit png depth image of camera {cam}")
    return CompressedImage(
        timestamp=stamp(t_ns), frame_id=frame_id(cam), data=buf.tobytes(), format="png"
    ).SerializeToString()


def decode_image(schema_name: str, data: bytes) -> np.ndarray:
    """Decode an image message of a softik recording.

    Returns:
        Colour as uint8 RGB, shape (H, W, 3), or depth as uint16, shape (H, W).

    Raises:
        RecordingError: An unknown schema, format or encoding.
    """
    if schema_name == RAW_IMAGE:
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
    if schema_name == COMPRESSED_IMAGE:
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
        f"schema {schema_name!r} is not an image; expected {RAW_IMAGE} or {COMPRESSED_IMAGE}"
    )


def check_image_channel(schema: str, encoding: str, topic: str) -> None:
    """Refuse an image channel extraction cannot decode.

    Raises:
        ExtractError: Not a protobuf Foxglove image.
    """
    if encoding != "protobuf" or schema not in (RAW_IMAGE, COMPRESSED_IMAGE):
        raise ExtractError(
            f"topic {topic!r} carries {schema or 'schemaless'!r} messages encoded as {encoding!r}; "
            f"expected protobuf {RAW_IMAGE} or {COMPRESSED_IMAGE}"
        )


def image(schema: str, data: bytes, kind: str, topic: str) -> np.ndarray:
    """Decode one image message of a topic as ``kind``, checking it is what the topic should carry.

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
    if kind == "grey" and schema == COMPRESSED_IMAGE:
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
