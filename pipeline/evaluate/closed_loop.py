"""Closed loop on the virtual rig: solve IK from a model, drive the simulated robot, measure.

For T held-out reachable targets (:mod:`pipeline.evaluate.targets`), four IK solvers each
produce a whole-step motor command, which is applied to the *perturbed* simulator; the error
is between the shape the robot then really takes and the target:

* **bundle** – the exported IK bundle, labelled from its manifest with what it holds (by
  default local first-order models on a tree partition, solved by the exact box solver);
* **global** – one polynomial of order ``global_order`` (5) over the whole motor box, fitted
  with :mod:`pipeline.models` on the same shape table and solved by the runtime's
  higher-order solver (first-order start, projected Levenberg–Marquardt);
* **model_based** – the digital twin (:mod:`pipeline.evaluate.model_based`): IK on the
  *nominal* simulator, multi-started from a coarse grid of it, knowing nothing of the
  instance, the recording or the bundle;
* **oracle** – IK on the simulator itself (:mod:`pipeline.evaluate.oracle`), warm-started
  from the bundle's answer and from the command of the training sample whose measured shape is
  nearest to the goal (the better of the two is kept; a slack tendon makes the objective flat
  along that motor, where one local search can stall): the accuracy limit of the robot at
  whole steps.

Per target, the *shape error* is the mean distance over the model's markers and the *tip
error* the distance of the model's tip marker (its last), both in mm. Everything between the
recording and the robot shows up here: measurement error in the table and model error; the
oracle's column is what remains when neither exists.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline._io import sha256_file
from pipeline._progress import progress_bar
from pipeline.config import params_hash
from pipeline.config.evaluate import EvaluateConfig
from pipeline.config.fit import FitTable
from pipeline.config.params import Params
from pipeline.errors import BundleError, NonConvergenceError
from pipeline.evaluate.model_based import DigitalTwin, nominal_twin
from pipeline.evaluate.oracle import solve_oracle
from pipeline.evaluate.targets import Targets, check_bundle_matches, draw_targets, shape_vector
from pipeline.rig.finger import VirtualFinger
from pipeline.runtime.bundle import IKBundle
from pipeline.runtime.partition import BOX_PARTITIONS
from pipeline.table import ShapeTable

__all__ = [
    "METHODS",
    "MethodErrors",
    "ClosedLoop",
    "global_model",
    "ik_method",
    "inputs_provenance",
    "model_label",
    "run_closed_loop",
    "stats",
]

METHODS = ("bundle", "global", "model_based", "oracle")
STAGE_VERSION = 4  # bump when the evaluation or its report changes, so old reports are redone


def model_label(manifest: dict[str, Any]) -> str:
    """What a bundle holds, from its manifest, e.g. ``"33 local first-order models (tree)"``."""
    order, regions = manifest.get("order"), manifest.get("regions")
    degree = "first-order" if order == 1 else f"order-{order}"
    if regions == 1:
        return f"one global {degree} model"
    return f"{regions} local {degree} models ({manifest.get('partition')})"


def ik_method(manifest: dict[str, Any]) -> str:
    """How the runtime solves IK for a bundle with this manifest (see :mod:`pipeline.runtime.dispatch`)."""
    if manifest.get("order") != 1:
        return "projected Levenberg-Marquardt from a first-order start"
    if manifest.get("partition") in BOX_PARTITIONS or manifest.get("regions") == 1:
        return "an exact box-constrained QP per region"
    return "exact branch and bound over the k-means cells"


def stats(values: np.ndarray) -> dict[str, float]:
    """Mean, median, 95th percentile and maximum of the finite ``values``."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not v.size:
        return {k: float("nan") for k in ("mean", "median", "p95", "max")}
    return {
        "mean": float(v.mean()),
        "median": float(np.median(v)),
        "p95": float(np.percentile(v, 95)),
        "max": float(v.max()),
    }


@dataclass(frozen=True, eq=False)
class MethodErrors:
    """One solver's closed-loop errors over the targets.

    Attributes:
        name: One of :data:`METHODS`.
        label: What the method is, for tables.
        alpha: Commands it sent [steps], shape (T, P); NaN rows where it failed.
        shape_mm: Mean marker distance per target [mm], shape (T,); NaN where the simulator failed.
        tip_mm: Tip marker distance per target [mm], shape (T,).
        simulations: Simulator solves the method itself needed (the oracle's or the digital
            twin's search), total.
    """

    name: str
    label: str
    alpha: np.ndarray
    shape_mm: np.ndarray
    tip_mm: np.ndarray
    simulations: int = 0

    @property
    def failed(self) -> int:
        """Targets where the simulator did not converge at the method's command."""
        return int(np.count_nonzero(~np.isfinite(self.shape_mm)))

    def summary(self) -> dict[str, Any]:
        """JSON-ready statistics."""
        return {
            "label": self.label,
            "shape_mm": stats(self.shape_mm),
            "tip_mm": stats(self.tip_mm),
            "failed": self.failed,
            "simulations": self.simulations,
        }


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """A closed-loop evaluation.

    Attributes:
        targets: The held-out targets.
        methods: Errors per method, in :data:`METHODS` order.
        marker_ids: The model's marker ids.
    """

    targets: Targets
    methods: tuple[MethodErrors, ...]
    marker_ids: tuple[int, ...]

    def method(self, name: str) -> MethodErrors:
        """The errors of method ``name``."""
        for m in self.methods:
            if m.name == name:
                return m
        raise KeyError(f"no method {name!r}; have {[m.name for m in self.methods]}")


def global_model(table: ShapeTable, order: int, fit: FitTable) -> IKBundle:
    """A single polynomial of ``order`` over the whole motor box, fitted on ``table`` with the
    ``[fit]`` settings ``fit``, as a solver."""
    from pipeline.models.fit import FitData, fit_model

    config = fit.config(order=order, partition="grid", regions=1, grid_shape=None, selector=False)
    model = fit_model(FitData.from_table(table), config)
    return IKBundle(model, {"reach_tolerance_mm": 1.0})


def _apply(
    finger: VirtualFinger, alpha: np.ndarray, targets: Targets, i: int, ids: list[int]
) -> tuple[float, float]:
    """Drive the simulator to ``alpha``; (shape error, tip error) against target i [mm]."""
    try:
        state = finger.solve(alpha)
    except NonConvergenceError:
        return float("nan"), float("nan")
    d = np.linalg.norm((shape_vector(state, ids) - targets.shapes[i]).reshape(-1, 3), axis=1) * 1e3
    return float(d.mean()), float(d[-1])


def _nearest_sample(table: ShapeTable, goal: np.ndarray) -> np.ndarray:
    """The command of the training sample whose measured shape is nearest to ``goal`` [steps]."""
    d = np.asarray(table.shapes) - goal  # (S, N), NaN where unseen
    return np.asarray(table.alpha)[int(np.argmin(np.nanmean(d * d, axis=1)))]


def _unique(starts: list[np.ndarray]) -> list[np.ndarray]:
    out: list[np.ndarray] = []
    for a in starts:
        if not any(np.array_equal(a, b) for b in out):
            out.append(a)
    return out


def _command(finger: VirtualFinger, alpha: np.ndarray) -> np.ndarray:
    """Whole steps within the motor limits."""
    lo, hi = np.array(finger.motors.min_steps), np.array(finger.motors.max_steps)
    return np.clip(np.rint(alpha), lo, hi)


def run_closed_loop(
    bundle: IKBundle,
    table: ShapeTable,
    finger: VirtualFinger,
    config: EvaluateConfig,
    fit: FitTable | None = None,
    *,
    nominal: VirtualFinger | None = None,
    name: str = "bundle",
    quiet: bool = True,
) -> ClosedLoop:
    """Evaluate ``bundle`` in closed loop on ``finger`` (see the module docstring).

    Args:
        bundle: The exported IK bundle.
        table: The shape table the bundle was fitted on (the global model is fitted on it too).
        finger: The perturbed simulator.
        config: Number of targets, seed, global order, oracle settings.
        fit: The ``[fit]`` settings (ridge) for the global model (``Params.fit``; None:
            every default).
        nominal: The digital twin's simulator; default the nominal design of ``finger``.
        name: The bundle's name, for messages.
        quiet: No progress bar.

    Raises:
        BundleError: The bundle describes another robot, frame or table.
    """
    ids = [int(i) for i in bundle.marker_ids]
    check_bundle_matches(finger, ids, bundle.manifest, name)
    if [int(i) for i in table.marker_ids] != ids:
        raise BundleError(
            f"{name}: marker ids {ids} differ from the shape table's {list(table.marker_ids)}; "
            "pass the table the bundle was exported from"
        )
    values = (table.metadata.get("params") or {}).get("values") or {}
    if (values.get("extract") or {}).get("mode") == "centerline":
        raise BundleError(
            f"{name}: its table was extracted in centerline mode (backbone stations, not marker "
            'centres); the closed loop compares marker centres: extract with [extract] mode = "markers"'
        )
    solver = global_model(table, config.global_order, fit if fit is not None else FitTable())
    box = (bundle.lower, bundle.upper)
    t = config.targets
    with progress_bar(quiet) as bar:
        targets = draw_targets(
            finger, ids, t, config.seed, box, table.alpha, bar.task("targets", t)
        )
        twin = DigitalTwin(
            nominal if nominal is not None else nominal_twin(finger),
            ids,
            box,
            grid=config.model_grid,
            starts=config.model_starts,
            step=config.oracle_step,
            iterations=config.oracle_iterations,
            polish=config.oracle_polish,
        )
        step = bar.task("closed loop", t)
        cols: dict[str, list[Any]] = {m: [] for m in METHODS}
        sims = 0
        for i in range(t):
            goal = targets.shapes[i]
            a_bundle = _command(finger, bundle.solve(goal, round_steps=True).alpha)
            a_global = _command(finger, solver.solve(goal, round_steps=True).alpha)
            runs = [
                solve_oracle(
                    finger,
                    ids,
                    goal,
                    start,
                    step=config.oracle_step,
                    iterations=config.oracle_iterations,
                    polish=config.oracle_polish,
                    box=box,
                )  # fmt: skip
                for start in _unique([a_bundle, _nearest_sample(table, goal)])
            ]
            oracle = min(runs, key=lambda r: r.objective)
            sims += sum(r.simulations for r in runs)
            a_twin = twin.solve(goal).alpha
            for m, a in zip(METHODS, (a_bundle, a_global, a_twin, oracle.alpha), strict=True):
                cols[m].append((a, *_apply(finger, a, targets, i, ids)))
            step()
    labels = {
        "bundle": f"bundle: {model_label(bundle.manifest)}",
        "global": f"global order {config.global_order} (1 region)",
        "model_based": "model-based (IK on the nominal simulator)",
        "oracle": "oracle (IK on the simulator)",
    }
    methods = tuple(
        MethodErrors(
            m,
            labels[m],
            np.array([c[0] for c in cols[m]]),
            np.array([c[1] for c in cols[m]]),
            np.array([c[2] for c in cols[m]]),
            {"oracle": sims, "model_based": twin.simulations}.get(m, 0),
        )
        for m in METHODS
    )
    return ClosedLoop(targets, methods, tuple(ids))


def inputs_provenance(
    bundle_path: str | os.PathLike[str],
    table_path: str | os.PathLike[str],
    config: EvaluateConfig,
    params: Params,
) -> dict[str, Any]:
    """What decides whether a closed-loop report is up to date (with the hashes of the
    ``[rig]`` and ``[fit]`` tables of ``params``, as given)."""
    return {
        "stage_version": STAGE_VERSION,
        "bundle": Path(bundle_path).name,
        "bundle_sha256": sha256_file(bundle_path),
        "table": Path(table_path).name,
        "table_sha256": sha256_file(table_path),
        "evaluate": config.to_json(),
        "rig_params_sha256": params_hash(params.table("rig")),
        "fit_params_sha256": params_hash(params.fit.params),
    }
