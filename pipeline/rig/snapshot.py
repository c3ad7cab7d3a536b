"""Write RGB-D frames as files a person can open: colour PNG, 16-bit depth PNG, a colourised
depth PNG and the intrinsics (with the depth scale) as JSON.

The 16-bit PNG holds the raw depth units (multiply by ``depth_scale`` for metres), exactly as
RealSense tools save them. The colourised image maps the valid depth range of the frame
(0.1th to 99.5th percentile) onto OpenCV's TURBO colour map, near = red, far = blue; invalid
pixels are black.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from pipeline._io import atomic_write_bytes, atomic_write_text
from pipeline.cameras.camera import RGBDFrame

__all__ = ["colorize_depth", "write_snapshot"]


def colorize_depth(frame: RGBDFrame) -> np.ndarray:
    """A BGR picture of the frame's depth, uint8, shape (H, W, 3)."""
    valid = frame.depth > 0
    out = np.zeros((*frame.depth.shape, 3), np.uint8)
    if not valid.any():
        return out
    lo, hi = np.percentile(frame.depth[valid], [0.1, 99.5])
    scaled = np.clip((frame.depth.astype(float) - lo) / max(hi - lo, 1.0), 0.0, 1.0)
    mapped = cv2.applyColorMap(np.rint(255 * (1.0 - scaled)).astype(np.uint8), cv2.COLORMAP_TURBO)
    out[valid] = mapped[valid]
    return out


def _png(image: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", image)
    if not ok:
        raise ValueError(f"PNG encoding failed for an image {image.dtype} {image.shape}")
    return buf.tobytes()


def write_snapshot(frames: Sequence[RGBDFrame], out_dir: str | Path) -> list[Path]:
    """Write ``camI_color.png``, ``camI_depth.png``, ``camI_depth_color.png`` and ``camI_intrinsics.json``.

    Args:
        frames: One frame per camera, in camera order.
        out_dir: Folder to write into (created if needed).

    Returns:
        The paths written.
    """
    out = Path(out_dir)
    written: list[Path] = []
    for i, f in enumerate(frames):
        files = {
            f"cam{i}_color.png": _png(cv2.cvtColor(f.color, cv2.COLOR_RGB2BGR)),
            f"cam{i}_depth.png": _png(f.depth),
            f"cam{i}_depth_color.png": _png(colorize_depth(f)),
        }
        for name, data in files.items():
            atomic_write_bytes(out / name, data)
            written.append(out / name)
        meta = {
            "serial": f.serial,
            "frame_number": f.frame_number,
            "timestamp": f.timestamp,
            "timestamp_domain": f.timestamp_domain,
            "depth_scale": f.depth_scale,
            "depth_units": "depth [m] = depth.png value * depth_scale; 0 = no measurement",
            "intrinsics": f.intrinsics.to_dict(),
        }
        atomic_write_text(out / f"cam{i}_intrinsics.json", json.dumps(meta, indent=2) + "\n")
        written.append(out / f"cam{i}_intrinsics.json")
    return written
