"""Virtual finger: static solve time along a grid sweep, cold start, and discretisation error.

Run: ``python benchmarks/bench_sim.py`` (``make bench`` runs it). Targets from issue 2: one
static solve at the default discretisation ≤ 20 ms median on one core, warm-started along a
grid sweep; the cold-start time is reported beside it.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from pipeline.config import load_params  # noqa: E402
from pipeline.config.params import Params
from pipeline.rig.finger import VirtualFinger, load_finger  # noqa: E402
from pipeline.rig.shape_plot import plot_shapes  # noqa: E402
from pipeline.rig.spec import SolverSettings  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
PARAMS = ROOT / "params.toml"
FIGURE = ROOT / "reports" / "virtual-finger.png"


def _grid(lo: list[int], hi: list[int], n: int) -> list[tuple[int, int]]:
    """A serpentine n × n grid over the motor box, as a sweep would visit it."""
    a = np.round(np.linspace(lo[0], hi[0], n)).astype(int)
    b = np.round(np.linspace(lo[1], hi[1], n)).astype(int)
    out = []
    for i, ai in enumerate(a):
        for bj in b if i % 2 == 0 else b[::-1]:
            out.append((int(ai), int(bj)))
    return out


def _sweep(finger: VirtualFinger, grid: list[tuple[int, int]]) -> np.ndarray:
    """Time of each solve along the grid [ms], shape (len(grid),)."""
    out = []
    for alpha in grid:
        t0 = time.perf_counter()
        finger.solve(alpha)
        out.append(time.perf_counter() - t0)
    return np.array(out) * 1e3


def main() -> None:
    params = load_params(PARAMS)
    t0 = time.perf_counter()
    finger = load_finger(Params.of(params).rig)
    finger.solve([0, 0])
    first = time.perf_counter() - t0
    lo, hi = finger.motors.min_steps, finger.motors.max_steps

    fresh = load_finger(Params.of(params).rig)
    t0 = time.perf_counter()
    fresh.solve([0, 0])
    cold_rest = time.perf_counter() - t0
    fresh = load_finger(Params.of(params).rig)
    t0 = time.perf_counter()
    fresh.solve([hi[0], lo[1]])
    cold_far = time.perf_counter() - t0

    grid = _grid(lo, hi, 17)
    times = _sweep(finger, grid)  # builds the warm-start lattice as it goes
    again = _sweep(finger, grid)  # lattice cached

    shooter = finger._shooter
    vu0 = np.tile(shooter.wstar, (9, 1))
    tau = np.ones((9, shooter.P))
    reps = 50
    t0 = time.perf_counter()
    for _ in range(reps):
        shooter.run(vu0, tau, keep=True)
    compiled = (time.perf_counter() - t0) / reps * 1e3
    t0 = time.perf_counter()
    for _ in range(5):
        shooter.run_numpy(vu0, tau, keep=True)
    reference = (time.perf_counter() - t0) / 5 * 1e3

    fine = VirtualFinger(finger.spec, SolverSettings(steps=192))
    err = max(
        float(
            np.max(
                np.linalg.norm(
                    finger.solve(a).marker_centers() - fine.solve(a).marker_centers(), axis=1
                )
            )
        )
        for a in [(hi[0], lo[1]), (lo[0], hi[1]), (hi[0], hi[1]), (hi[0] // 2, 0)]
    )

    fan = [(a, -a) for a in (-hi[0], -600, -300, 0, 300, 600, hi[0])]
    states = [finger.solve(a) for a in fan] + [
        finger.solve((hi[0], 0)),
        finger.solve((hi[0], hi[1])),
    ]
    weightless = VirtualFinger(finger.spec.with_(gravity=0.0), finger.solver).solve((hi[0], lo[1]))
    labels = [f"α = {a}" for a in fan]
    labels += [f"α = {(hi[0], 0)}, antagonist held", f"α = {(hi[0], hi[1])}, both pulled"]
    labels += [f"α = {(hi[0], lo[1])} without gravity"]
    title = f"virtual finger (instance seed {finger.ground_truth.seed}) over its motor range"
    plot_shapes(
        [*states, weightless], FIGURE, title=title, cube_side=finger.spec.cube_side, labels=labels
    )

    print(
        f"virtual finger: {len(shooter.steps)} RK4 steps, {shooter.P} tendons, grid sweep {len(grid)} points"
    )
    print(
        f"  solve, first sweep (builds warm-start lattice)   median {np.median(times):6.2f} ms  "
        f"p90 {np.percentile(times, 90):6.2f} ms  max {times.max():7.1f} ms   target median <= 20 ms"
    )
    print(
        f"  solve, second sweep (lattice cached)             median {np.median(again):6.2f} ms  "
        f"p90 {np.percentile(again, 90):6.2f} ms  max {again.max():7.1f} ms   target median <= 20 ms"
    )
    print(f"  cold start, alpha = 0 (new finger)               {cold_rest * 1e3:8.1f} ms")
    print(f"  cold start, alpha = ({hi[0]}, {lo[1]}) (new finger)      {cold_far * 1e3:8.1f} ms")
    print(f"  first solve in this process (kernel load/compile) {first * 1e3:7.1f} ms")
    print(
        f"  one batched pass of 9 shots: compiled {compiled:.2f} ms, numpy reference {reference:.1f} ms"
    )
    print(f"  shapes over the motor range: {FIGURE.relative_to(ROOT)}")
    print(
        f"  discretisation error vs 192 steps (max marker)   {err * 1e6:8.3f} um   target << 0.1 mm"
    )


if __name__ == "__main__":
    main()
