"""A small stand-in rig for the record tests: the real virtual board, cameras with tiny frames.

The frames depend only on the motors' physical positions, the seed, the camera and the frame
number (as the virtual cameras' do), so resumed and uninterrupted recordings must agree.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.config.params import Params
from pipeline.record.rig import Rig
from pipeline.rig.board import Faults, VirtualBoard, open_board


@dataclass(frozen=True)
class TinyIntrinsics:
    width: int = 32
    height: int = 24
    fx: float = 30.0
    fy: float = 30.0
    ppx: float = 15.5
    ppy: float = 11.5
    model: str = "none"
    coeffs: tuple[float, ...] = (0.0,) * 5

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in vars(self).items()}


@dataclass(frozen=True)
class TinyFrame:
    color: np.ndarray
    depth: np.ndarray
    intrinsics: TinyIntrinsics
    depth_scale: float = 1e-4


class TinyCamera:
    """Frames of a few hundred pixels whose content encodes the finger's motor positions."""

    def __init__(self, index: int, seed: int) -> None:
        self.index, self.seed = index, seed
        self.serial = f"tiny-{index}"
        self.intrinsics = TinyIntrinsics()
        self.depth_scale = 1e-4
        self._alpha = np.zeros(2)
        self._n = 0
        self.captured: list[TinyFrame] = []

    def set_finger_state(self, alpha: np.ndarray) -> None:
        self._alpha = np.asarray(alpha, float)

    def seek(self, n: int) -> None:
        self._n = n

    def capture(self) -> TinyFrame:
        rng = np.random.default_rng((self.seed, self.index, self._n))
        self._n += 1
        i = self.intrinsics
        base = 3000 + 0.5 * self._alpha[0] - 0.25 * self._alpha[1]
        depth = (base + rng.integers(0, 200, (i.height, i.width))).astype(np.uint16)
        depth[rng.random((i.height, i.width)) < 0.05] = 0
        color = rng.integers(0, 256, (i.height, i.width, 3), dtype=np.uint8)
        frame = TinyFrame(color, depth, i)
        self.captured.append(frame)
        return frame

    def close(self) -> None:
        pass


def tiny_params(params: dict, grid: int = 3, random: int = 2, cameras: int = 1) -> dict:
    """The checkout's params with a tiny plan and the robot's limits."""
    p = {k: dict(v) if isinstance(v, dict) else v for k, v in params.items()}
    p.setdefault("rig", {})
    p["rig"] = {
        **p["rig"],
        "motors": {
            **p["rig"].get("motors", {}),
            "min_steps": [-1000, -1000],
            "max_steps": [1000, 1000],
        },
    }
    p["cameras"] = {**p.get("cameras", {}), "count": cameras, "fps": 30}
    p["serial"] = {
        **p["serial"],
        "timeout": 0.03,
        "retries": 8,
        "virtual": {"time_scale": 500.0, "boot_delay": 0.5},
    }
    p["record"] = {
        **p["record"],
        "grid": grid,
        "random": random,
        "color_format": "png",
        "depth_format": "png",
        "sweep_min": [],  # the whole motor box
        "home": False,  # tiny frames show no finger to home from (tests/test_homing.py homes)
    }
    return p


def tiny_rig(
    params: Params,
    seed: int | None = None,
    faults: Faults | None = None,
    cameras_out: list | None = None,
) -> Rig:
    """The virtual board and TinyCameras, wired like ``open_rig``; the 'finger' is the motor positions."""
    config = params.board
    vb = VirtualBoard(
        config.n_motors,
        protocol=config.protocol,
        max_speed=config.max_speed,
        acceleration=config.acceleration,
        time_scale=params.table("serial.virtual")["time_scale"],
        boot_delay=0.5,
        faults=faults,
        cube_firmware=config.cube_firmware,
    )
    vb.start()
    board = open_board(config, vb.path)
    cams = [TinyCamera(i, seed or 0) for i in range(params.table("cameras")["count"])]
    if cameras_out is not None:
        cameras_out.extend(cams)

    def show(alpha: np.ndarray) -> None:
        for cam in cams:
            cam.set_finger_state(alpha)

    return Rig(board, cams, config, vb, solve=lambda alpha: alpha, show=show)


def record_and_kill(script: str, out: Path, after: int, env: dict | None = None) -> int:
    """Run a recording ``script`` in a subprocess, SIGKILL it once ``after`` samples are written.

    Returns:
        The samples the kill left in ``out``'s parts folder.
    """
    proc = subprocess.Popen([sys.executable, "-c", script], env=env)
    parts = out.with_name(out.name + ".parts")
    deadline = time.monotonic() + 120
    while (
        len(list(parts.glob("sample-*.mcap"))) < after
        and time.monotonic() < deadline
        and proc.poll() is None
    ):
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    return len(list(parts.glob("sample-*.mcap")))
