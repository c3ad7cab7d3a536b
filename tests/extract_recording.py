"""A small MCAP recording in the `softik record` layout, written from synthetic scenes.

It lets the reader and the bad-input tests run on files with known content and on files the
tests corrupt on purpose, independent of the recorder.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from foxglove_schemas_protobuf.CameraCalibration_pb2 import CameraCalibration
from foxglove_schemas_protobuf.RawImage_pb2 import RawImage
from mcap.writer import CompressionType, Writer
from mcap_protobuf.schema import build_file_descriptor_set

from pipeline.cameras.camera import Intrinsics


def _schema(writer: Writer, cls) -> int:
    return writer.register_schema(
        name=cls.DESCRIPTOR.full_name,
        encoding="protobuf",
        data=build_file_descriptor_set(cls).SerializeToString(),
    )


def write_recording(
    path: Path,
    frames: list[list[tuple[np.ndarray, np.ndarray]]],
    lens: Intrinsics,
    alphas: list[list[float]],
    depth_scale: float = 1e-4,
    chunk_size: int = 256 * 1024,
    planned: int | None = None,
    color_encoding: str = "rgb8",
) -> None:
    """Write samples of one camera's frames.

    Args:
        path: Output file.
        frames: Per sample, a list of (colour RGB uint8 (H, W, 3), depth [m] (H, W)).
        lens: The camera's lens.
        alphas: Motor positions per sample [steps].
        depth_scale: Metres per depth unit.
        chunk_size: MCAP chunk size [bytes].
        planned: Samples in the plan (metadata), default len(frames).
        color_encoding: RawImage encoding of colour frames.
    """
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        w.start(profile="", library="softik-tests")
        w.add_metadata(
            "softik.recording",
            {
                "depth_scales": json.dumps({"cam0": depth_scale}),
                "plan": json.dumps({"samples": planned or len(frames)}),
            },
        )
        raw, cal = _schema(w, RawImage), _schema(w, CameraCalibration)
        ev_schema = w.register_schema(
            name="softik.SampleEvent", encoding="jsonschema", data=b'{"type":"object"}'
        )
        ch_c = w.register_channel("/cam0/color/image_raw", "protobuf", raw)
        ch_d = w.register_channel("/cam0/aligned_depth_to_color/image_raw", "protobuf", raw)
        ch_i = w.register_channel("/cam0/color/camera_info", "protobuf", cal)
        ch_e = w.register_channel("/softik/sample", "json", ev_schema)
        info = CameraCalibration(
            width=lens.width,
            height=lens.height,
            distortion_model="plumb_bob",
            D=list(lens.coeffs),
            K=lens.camera_matrix().ravel().tolist(),
        )
        t = 1_000_000_000
        w.add_message(ch_i, log_time=t, publish_time=t, data=info.SerializeToString())
        for i, (sample_frames, alpha) in enumerate(zip(frames, alphas, strict=True)):
            t += 1000
            w.add_message(
                ch_e,
                log_time=t,
                publish_time=t,
                data=json.dumps(
                    {"event": "start", "sample": i, "alpha": alpha, "split": "grid"}
                ).encode(),
            )
            for color, depth in sample_frames:
                t += 1000
                c = color[:, :, ::-1] if color_encoding == "bgr8" else color
                msg = RawImage(
                    width=lens.width,
                    height=lens.height,
                    encoding=color_encoding,
                    step=lens.width * 3,
                    data=np.ascontiguousarray(c).tobytes(),
                )
                w.add_message(ch_c, log_time=t, publish_time=t, data=msg.SerializeToString())
                d = np.clip(np.round(depth / depth_scale), 0, 65535).astype("<u2")
                msg = RawImage(
                    width=lens.width,
                    height=lens.height,
                    encoding="16UC1",
                    step=lens.width * 2,
                    data=d.tobytes(),
                )
                w.add_message(ch_d, log_time=t, publish_time=t, data=msg.SerializeToString())
            t += 1000
            w.add_message(
                ch_e,
                log_time=t,
                publish_time=t,
                data=json.dumps({"event": "end", "sample": i}).encode(),
            )
        w.finish()
