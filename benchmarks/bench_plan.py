"""Sampling plans at equal sample count: forward error of the grid and the adaptive plan.

For each robot and budget B = L^P, the grid plan (L levels per motor) and the adaptive plan
(budget B, the default first batch and rounds) are recorded on the virtual rig and extracted
(camera data only). Each table gets the model the pipeline would export among first-order
tree models: ``softik validate``'s 5-fold study over the default region counts, fitted to the
samples and to the spline, its best configuration by mean forward error refitted on every
sample. That model's forward error is then measured against **simulator truth** on the same
held-out samples for every plan: the plans' own ``random`` validation samples of
``plan_seed`` (uniform whole steps over the box the plans sweep: from home up to the motor
limits), ``--held-out`` of them, the truth counted from where each recording homed the motors.
Truth is used for this evaluation only; extract, fit and the adaptive placement never see it.

Robots: ``two``, the default rig (P = 2); ``three``, the default rig with three tendons at
120° (5 mm from the centreline), motor limits [0, 800] each, and four cameras.

Run: ``python benchmarks/bench_plan.py [--robot two|three|both] [--budgets B ...]
[--held-out N] [--png reports/plan_curves.png]``. Prints one row per (robot, budget) and a
verdict, and draws the curves.
"""

from __future__ import annotations

import argparse
import copy
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from pipeline.config import load_params
from pipeline.config.params import Params
from pipeline.config.record import sweep_box
from pipeline.evaluate.targets import shape_vector
from pipeline.extract.cli_support import run_from_params
from pipeline.models.fit import FitConfig, FitData, fit_model
from pipeline.record import record
from pipeline.record.plan import random_points
from pipeline.rig.finger import load_finger
from pipeline.table import ShapeTable, read_table
from pipeline.validate.metrics import prediction_errors
from pipeline.validate.study import StudyConfig, run_study

BUDGETS = {"two": (64, 121, 225), "three": (64, 125, 216)}
"""Sample counts compared: perfect squares and cubes, so a grid of that many exists."""


def robot_params(robot: str, base: str) -> dict:
    """The params of a robot: the checkout's, or its three-tendon variant."""
    p = load_params(base)
    if robot == "three":
        p = copy.deepcopy(p)
        angles = np.radians([0.0, 120.0, 240.0])
        t = p["rig"]["tendons"]
        t["offsets"] = [
            [round(0.005 * math.cos(a), 9), round(0.005 * math.sin(a), 9)] for a in angles
        ]
        for key in ("ends", "twist", "stiffness"):
            t[key] = [t[key][0]] * 3
        p["rig"]["motors"]["min_steps"] = [0, 0, 0]
        p["rig"]["motors"]["max_steps"] = [800, 800, 800]
        p["cameras"]["count"] = 4
    return p


def held_out(params: dict, n: int) -> np.ndarray:
    """The plans' own random samples [steps] (n, P): uniform whole steps over the box the plans
    sweep (from home up to the motor limits, as ``record`` samples it)."""
    ps = Params.of(params)
    cfg, board = ps.record_config(), ps.board
    lo, hi = sweep_box(board.min_steps, board.max_steps, cfg.sweep_min, cfg.sweep_max, cfg.home)
    return random_points(np.asarray(lo), np.asarray(hi), n, cfg.plan_seed)


def truth_at(params: dict, table: ShapeTable, alpha: np.ndarray) -> np.ndarray:
    """The true shapes [m] (n, 3M) at ``alpha`` [steps] of the robot ``table`` was recorded on,
    its commands counted from where that recording homed the motors."""
    home = ((table.metadata.get("source") or {}).get("home") or {}).get("offsets")
    finger = load_finger(Params.of(params).rig, home=home)
    ids = list(finger.spec.markers.ids)
    return np.stack([shape_vector(finger.solve(a), ids) for a in alpha])


def exported_model(data: FitData):  # noqa: ANN201
    """validate's pick among first-order tree models (samples and spline targets), refitted."""
    config = StudyConfig(
        orders=(1,),
        partitions=("tree",),
        targets=("samples", "spline"),
        peers=(),
        ik_samples=1,
        ik_samples_iterative=0,
    )
    rows = run_study(data, config).rows
    scores: dict[tuple[str, int], list[float]] = {}
    for r in rows:
        scores.setdefault((r["target"], r["requested"]), []).append(r["forward_mean_mm"])
    full = {k: v for k, v in scores.items() if len(v) == config.folds}
    target, regions = min(full, key=lambda k: (np.mean(full[k]), k[1]))
    fit = FitConfig(order=1, partition="tree", regions=regions, target=target, selector=False)
    return fit_model(data, fit), f"{target} R={regions}"


def measure(params: dict, plan: dict, folder: Path, name: str, truth: np.ndarray) -> dict:
    """Record and extract one plan; the exported model's forward error at the held-out
    samples ``truth`` [steps] (n, P), against the simulator's shapes there."""
    p = copy.deepcopy(params)
    for key in ("plan", "grid", "budget", "first_batch", "rounds"):  # the params file's own plan
        p["record"].pop(key, None)
    p["record"].update(plan)
    out, table_path = folder / f"{name}.mcap", folder / f"{name}.parquet"
    t0 = time.perf_counter()
    r = record(Params.of(p), out, quiet=True)
    t1 = time.perf_counter()
    run_from_params(out, table_path, Params.of(p), quiet=True)
    table = read_table(table_path)
    model, pick = exported_model(FitData.from_table(table))
    mean, p95 = prediction_errors(model.predict(truth.astype(float)), truth_at(p, table, truth))
    return {
        "samples": r.samples,
        "mean": mean,
        "p95": p95,
        "pick": pick,
        "record_s": t1 - t0,
        "s": time.perf_counter() - t0,
        "alpha": np.asarray(table.alpha),
    }


def draw(results: dict, png: Path) -> None:
    """Forward error against samples, one panel per robot, grid and adaptive."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results), figsize=(5.2 * len(results), 4.0), squeeze=False)
    for ax, (_robot, rows) in zip(axes[0], results.items(), strict=True):
        for plan, style in (("grid", "o-"), ("adaptive", "s-")):
            n = [r[plan]["samples"] for r in rows]
            ax.plot(n, [r[plan]["mean"] for r in rows], style, label=f"{plan} (mean)")
            ax.plot(n, [r[plan]["p95"] for r in rows], style, alpha=0.35, label=f"{plan} (p95)")
        p = rows[0]["grid"]["alpha"].shape[1]
        ax.set(title=f"P = {p}", xlabel="samples", ylabel="forward error on held-out truth [mm]")
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--params", default="params.toml")
    ap.add_argument("--robot", choices=("two", "three", "both"), default="both")
    ap.add_argument("--budgets", type=int, nargs="*", default=None)
    ap.add_argument("--held-out", type=int, default=100)
    ap.add_argument("--png", type=Path, default=Path("reports/plan_curves.png"))
    args = ap.parse_args()
    robots = ("two", "three") if args.robot == "both" else (args.robot,)
    results: dict[str, list[dict]] = {}
    print(
        "robot  samples  grid mean/p95 [mm]  adaptive mean/p95 [mm]  ratio  picks (grid | adaptive)"
    )
    for robot in robots:
        params = robot_params(robot, args.params)
        truth = held_out(params, args.held_out)
        p = truth.shape[1]
        results[robot] = []
        for budget in args.budgets or BUDGETS[robot]:
            levels = round(budget ** (1.0 / p))
            if levels**p != budget:
                raise SystemExit(
                    f"budget {budget} is not a perfect power {p}: no grid of that many"
                )
            with tempfile.TemporaryDirectory(dir="data" if Path("data").is_dir() else None) as tmp:
                grid = measure(
                    params, {"plan": "grid", "grid": levels, "random": 0}, Path(tmp), "grid", truth
                )
                adaptive = measure(
                    params,
                    {"plan": "adaptive", "budget": budget, "random": 0},
                    Path(tmp),
                    "adaptive",
                    truth,
                )
            results[robot].append({"grid": grid, "adaptive": adaptive})
            print(
                f"P={p:<4d} {budget:7d}  {grid['mean']:8.3f} / {grid['p95']:6.3f}    "
                f"{adaptive['mean']:8.3f} / {adaptive['p95']:6.3f}        "
                f"{adaptive['mean'] / grid['mean']:5.2f}  {grid['pick']} | {adaptive['pick']}  "
                f"({grid['s']:.0f} s, {adaptive['s']:.0f} s)",
                flush=True,
            )
    wins = [r["adaptive"]["mean"] <= r["grid"]["mean"] for rows in results.values() for r in rows]
    print(f"adaptive <= grid (mean forward error) at {sum(wins)} of {len(wins)} budgets")
    draw(results, args.png)
    print(f"plot: {args.png}")


if __name__ == "__main__":
    main()
