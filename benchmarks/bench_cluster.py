"""Cluster scaling benchmark: validate on the shared finger data, locally and on Dask.

Runs the same cross-validation study on the shared real finger data (``import-csv`` of
``data/external/learning-cube-finger``) four times and prints the wall time of each:

* locally, inline on one process, and on the local pool (one process per core);
* on a real Dask cluster on 127.0.0.1 (a ``dask scheduler`` and ``dask worker --nthreads 1``
  processes, started here) of one worker and of two workers.

Parallel efficiency is T(1 worker) / (W · T(W workers)), target ≥ 0.8 for two workers on two
idle cores; the cluster's overhead is T(1 worker) / T(inline) − 1. Workers import the pipeline
before timing starts (``Client.run``), so the figures are the study, not Python's imports.
Every run's scores (all but the timing columns) are checked to equal the inline run's.
The machine is shared: run it when it is idle, and read the load average printed beside.

Usage: ``python benchmarks/bench_cluster.py [--quick | --full]`` (``--full``: the default
study of ``[validate]``, all partitions, orders 1-5 and the original region list).
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from pipeline.cluster import ClusterConfig  # noqa: E402
from pipeline.import_csv import import_csv  # noqa: E402
from pipeline.models import FitData  # noqa: E402
from pipeline.table import read_table  # noqa: E402
from pipeline.validate import StudyConfig, run_study  # noqa: E402

FINGER = ROOT / "data" / "external" / "learning-cube-finger"
TIMING = ("fit_s", "ik_query_s")

if "--full" in sys.argv:
    STUDY = StudyConfig(folds=5)
elif "--quick" in sys.argv:
    STUDY = StudyConfig(folds=4, orders=(1, 2), partitions=("grid", "tree"), regions=(1, 9, 23))
else:
    STUDY = StudyConfig(
        folds=5, orders=(1, 2, 3), partitions=("grid", "tree"), regions=(1, 5, 9, 17, 33, 46)
    )


def _scores(result) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMING} for r in result.rows]


def _warm(address: str, data: FitData) -> None:
    """Warm the workers as the inline run's process is warmed: imports, then a tiny study."""
    from distributed import Client

    with Client(address, timeout=10, set_as_default=False) as client:
        client.run(__import__, "pipeline.validate.study")
        client.run(__import__, "sklearn.tree")
    run_study(data, replace_folds(STUDY), cluster=ClusterConfig(address))


def main() -> None:
    """Time the study locally and on one- and two-worker clusters; print the scaling table."""
    from dask_cluster import LocalDaskCluster

    with tempfile.TemporaryDirectory() as tmp:
        table = Path(tmp) / "finger.parquet"
        import_csv(FINGER / "alpha.csv", FINGER / "shapes.csv", table)
        data = FitData.from_table(read_table(table))
        n_tasks = STUDY.folds * len(STUDY.partitions)
        print(
            f"validate on the shared finger data ({data.alpha.shape[0]} samples): {STUDY.folds} folds x "
            f"partitions {list(STUDY.partitions)} = {n_tasks} tasks; orders {list(STUDY.orders)}, "
            f"regions {list(STUDY.regions)}; {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}"
        )
        run_study(data, replace_folds(STUDY), workers=1)  # warm this process (imports, numba)
        times: dict[str, float] = {}
        reference = None
        for label, workers in (("local, inline (1 process)", 1), ("local pool (all cores)", 0)):
            t0 = time.perf_counter()
            result = run_study(data, STUDY, workers=workers)
            times[label] = time.perf_counter() - t0
            reference = reference or _scores(result)
            assert _scores(result) == reference, label
            print(f"  {label:28s} {times[label]:7.1f} s")
        for n in (1, 2):
            folder = Path(tmp) / f"dask{n}"
            folder.mkdir()
            with LocalDaskCluster(folder, workers=n) as cluster:
                _warm(cluster.address, data)
                t0 = time.perf_counter()
                result = run_study(data, STUDY, cluster=ClusterConfig(cluster.address))
                times[n] = time.perf_counter() - t0
            assert _scores(result) == reference, f"{n} workers"
            print(
                f"  {f'Dask cluster, {n} worker(s)':28s} {times[n]:7.1f} s   (scores identical to local)"
            )
        inline = times["local, inline (1 process)"]
        eff = times[1] / (2 * times[2])
        print(f"  speed-up 2 workers vs 1:     {times[1] / times[2]:7.2f}x")
        print(f"  parallel efficiency (2):     {eff:7.2f}    target >= 0.80 (two idle cores)")
        print(
            f"  cluster overhead (1 worker): {times[1] / inline - 1:+7.1%}  vs inline (target <= +10%)"
        )


def replace_folds(study: StudyConfig) -> StudyConfig:
    """A tiny study of the same kind, to warm up imports and compiled kernels."""
    return StudyConfig(folds=2, orders=(1,), partitions=study.partitions, regions=(1,))


if __name__ == "__main__":
    main()
