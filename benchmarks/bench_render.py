"""Render time of one virtual camera's colour + depth frame at 640x480, with and without noise.

Target (issue 3): median <= 15 ms on one core with noise. OpenCV is limited to one thread;
the figure is wall time per ``capture()`` of the default camera 0 looking at the finger at
several motor commands, with the thread's CPU time beside it (what a busy machine does not
inflate) and the fastest frame. The one-off background render (walls and reference markers, cached
per camera) is reported separately.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path

import cv2
import numpy as np

from pipeline.config import load_params
from pipeline.config.params import Params
from pipeline.rig.camera_setup import load_cameras, show_finger
from pipeline.rig.finger import load_finger

REPO = Path(__file__).resolve().parent.parent
FRAMES = 60


def _median_ms(cam, states) -> tuple[float, float, float]:
    """Median wall, median thread and best wall time [ms] of capture() cycling through ``states``."""
    wall, cpu = [], []
    for i in range(FRAMES):
        show_finger([cam], states[i % len(states)])
        t0, c0 = time.perf_counter(), time.thread_time()
        cam.capture()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
    return 1e3 * float(np.median(wall)), 1e3 * float(np.median(cpu)), 1e3 * float(np.min(wall))


def main() -> None:
    cv2.setNumThreads(1)
    params = load_params(REPO / "params.toml")
    finger = load_finger(Params.of(params).rig)
    states = [finger.solve(a) for a in ([300, 0], [900, 0], [0, 700], [-500, 500])]
    for noise in (True, False):
        p = copy.deepcopy(params)
        p["cameras"]["noise"]["enabled"] = noise
        t0 = time.perf_counter()
        cam = load_cameras(Params.of(p).replace("cameras", count=1).cameras)[0]
        setup = time.perf_counter() - t0
        show_finger([cam], states[0])
        cam.capture()  # warm-up (noise banks)
        wall, cpu, best = _median_ms(cam, states)
        label = "with noise" if noise else "noise off "
        print(
            f"render 640x480 colour+depth {label}: median {wall:5.1f} ms wall, {cpu:5.1f} ms CPU, "
            f"best {best:5.1f} ms   (target: median <= 15 ms with noise)"
        )
    print(f"camera set-up incl. cached background render: {setup * 1e3:.0f} ms (once per camera)")


if __name__ == "__main__":
    main()
