"""Closed-loop benchmark: IK from the bundle applied to the virtual robot, and the ball task.

1. **Closed loop** (``softik evaluate``'s evaluation, 200 held-out targets): shape and tip
   error [mm] of the bundle (local first-order models), a global fifth-order model fitted on the
   same table, the model-based IK (the digital twin: the nominal simulator) and the oracle (IK
   on the simulator). Targets: the oracle ≈ 0 (every target is reachable at whole steps), and
   the seed paper's claim, "about 40 first-order local models are as accurate as one
   fifth-order model": a 40-region first-order tree fitted on the same table, closed-loop mean
   shape error no further above the global fifth order's than the table's own measurement
   error (the median distance of its marker centres from the simulator's truth at its
   commands), the most by which the cameras could tell the two apart. The bundle's ratio to the
   fifth order is printed too, without a target: over pulled tendons the map is smooth and the
   fifth order fits it to microns (docs/evaluate.md).
2. **Ball striking** (``softik demo strike --balls 50``): success rate, a hit being the tip
   within 5 mm of the ball's surface. Target: ≥ 90 %.

Cases: the default bundle (``models/ik_bundle.npz`` and the shape table it names, from
``make all``); when that is missing, a 40-region first-order tree fitted here on a noise-free
21 × 21 grid sampled from the simulator (model error only, no camera in the loop), said so in
the output. Usage: ``python benchmarks/bench_evaluate.py [--quick]``.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from pipeline.config import load_params  # noqa: E402
from pipeline.config.params import Params  # noqa: E402

QUICK = "--quick" in sys.argv


def _truth_bundle(params: dict, root: Path) -> tuple[Path, Path]:
    """A 40-region first-order bundle on a noise-free simulator grid, in ``root``."""
    from pipeline.evaluate.truth_table import grid_commands, truth_table
    from pipeline.export import export_bundle
    from pipeline.models.artifact import fit_file
    from pipeline.rig import load_finger
    from pipeline.table import write_table

    finger = load_finger(Params.of(params).rig)
    table = root / "data" / "shapes" / "truth.parquet"
    table.parent.mkdir(parents=True)
    write_table(table, truth_table(finger, grid_commands(finger, (21, 21))))
    model = root / "models" / "truth.model.npz"
    p = Params.of(params)
    fit_file(table, model, p.fit_config(order=1, partition="tree", regions=40), p.fit)
    bundle = root / "models" / "ik_bundle.npz"
    export_bundle(model, bundle, p.export)
    return bundle, table


def _case(params: dict, tmp: Path) -> tuple[str, Path, Path | None]:
    bundle = ROOT / "models" / "ik_bundle.npz"
    if bundle.is_file():
        return "default bundle (models/ik_bundle.npz)", bundle, None
    b, t = _truth_bundle(params, tmp)
    return "no models/ik_bundle.npz: 40-region tree on a noise-free 21x21 simulator grid", b, t


def closed_loop(params: dict, name: str, bundle: Path, table: Path | None, tmp: Path) -> None:
    """Print the closed-loop table of ``bundle``."""
    from pipeline.evaluate import evaluate

    targets = 40 if QUICK else int(params.get("evaluate", {}).get("targets", 200))
    t0 = time.perf_counter()
    result = evaluate(bundle, tmp / "report", Params.of(params), table_path=table, targets=targets)
    elapsed = time.perf_counter() - t0
    print(f"closed loop, {name}: {result.targets} targets in {elapsed:.0f} s")
    print(
        f"  {'[mm]':<40} {'shape mean':>10} {'median':>7} {'p95':>7} {'max':>7}   {'tip mean':>8} {'median':>7} {'p95':>7} {'max':>7}"
    )
    for m in result.methods.values():
        s, t = m["shape_mm"], m["tip_mm"]
        print(
            f"  {m['label']:<40} {s['mean']:>10.3f} {s['median']:>7.3f} {s['p95']:>7.3f} {s['max']:>7.3f}"
            f"   {t['mean']:>8.3f} {t['median']:>7.3f} {t['p95']:>7.3f} {t['max']:>7.3f}"
        )
    b, g, o = (result.methods[k]["shape_mm"]["mean"] for k in ("bundle", "global", "oracle"))
    print(f"  bundle / global order 5 shape error: {b / g:.2f}  (no target: see the claim below)")
    print(f"  oracle shape error: {o:.4f} mm  (target ~0: targets are reachable at whole steps)")
    _paper_claim(params, bundle, table, targets, g, tmp)


def _measurement_error_mm(params: dict, table_path: Path) -> float:
    """Median distance of the table's marker centres from the simulator's at its commands [mm]."""
    import numpy as np

    from pipeline.evaluate.stage import homed_fingers
    from pipeline.evaluate.targets import shape_vector
    from pipeline.table import read_table

    table = read_table(table_path)
    finger, _ = homed_fingers(Params.of(params), table)
    ids = [int(i) for i in table.marker_ids]
    shapes = np.asarray(table.shapes)
    d = [
        np.linalg.norm((shape_vector(finger.solve(a), ids) - s).reshape(-1, 3), axis=1)
        for a, s in zip(np.asarray(table.alpha), shapes, strict=True)
    ]
    return float(np.nanmedian(np.concatenate(d))) * 1e3


def _paper_claim(
    params: dict, bundle: Path, table: Path | None, targets: int, global_mm: float, tmp: Path
) -> None:
    """Print the seed paper's claim: 40 first-order regions against one fifth-order model."""
    from pipeline.evaluate import evaluate
    from pipeline.evaluate.stage import table_of
    from pipeline.export import export_bundle
    from pipeline.models.artifact import fit_file
    from pipeline.runtime.bundle import IKBundle

    table = table or table_of(bundle, IKBundle.load(bundle).manifest)
    p = Params.of(params)
    model, b40 = tmp / "claim40.model.npz", tmp / "claim40_bundle.npz"
    fit_file(table, model, p.fit_config(order=1, partition="tree", regions=40), p.fit)
    export_bundle(model, b40, p.export, p.fit)
    result = evaluate(b40, tmp / "claim40", Params.of(params), table_path=table, targets=targets)
    m40 = result.methods["bundle"]["shape_mm"]["mean"]
    noise = _measurement_error_mm(params, table)
    verdict = "holds" if m40 - global_mm <= noise else "does not hold"
    print(
        f"  seed paper's claim, 40 first-order tree regions on the same table: shape error "
        f"{m40:.3f} mm against global order 5's {global_mm:.3f} mm, {m40 - global_mm:+.3f} mm "
        f"(target <= the table's measurement error, {noise:.3f} mm median marker distance from "
        f"the simulator): {verdict}"
    )


def strike(params: dict, name: str, bundle: Path, tmp: Path) -> None:
    """Print the ball-striking success rate of ``bundle``."""
    from pipeline.demo.strike import run_strikes

    balls = 10 if QUICK else 50
    t0 = time.perf_counter()
    run = run_strikes(bundle, tmp / "strike.mcap", Params.of(params), balls)
    elapsed = time.perf_counter() - t0
    m = run.summary()
    print(f"ball striking, {name}: {balls} balls in {elapsed:.0f} s")
    print(
        f"  success rate {100 * m['success_rate']:.0f} % ({m['hits']}/{m['balls']}, hit = tip within "
        f"{run.hit_mm:g} mm of the ball's surface)  (target >= 90 %)"
    )
    print(
        f"  miss median {m['miss_median_mm']:.2f} mm, max {m['miss_max_mm']:.2f} mm; ball detection error "
        f"median {m['detection_median_mm']:.2f} mm, max {m['detection_max_mm']:.2f} mm"
    )


def main() -> None:
    params = load_params(ROOT / "params.toml")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        name, bundle, table = _case(params, tmp)
        closed_loop(params, name, bundle, table, tmp)
        strike(params, name, bundle, tmp)


if __name__ == "__main__":
    main()
