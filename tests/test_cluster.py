"""extract and validate on a real Dask cluster (a scheduler and worker processes on 127.0.0.1).

Cluster runs are compared with local runs byte for byte. The timing columns of validate
(``fit_s``, ``ik_query_s``, and the study's wall time in ``report.md``) measure the machine,
not the data, and differ between any two runs, local or not; everything else must match.
"""

from __future__ import annotations

import csv
import io
import json
import socket
import sys
import time
from dataclasses import replace

import pytest
from extract_recording import write_recording
from extract_scenes import default_lens, finger_markers, render, to_camera, wall_scene

from pipeline.cli import run
from pipeline.cluster import ClusterConfig
from pipeline.compute import map_tasks
from pipeline.config.compute import cluster_from_params
from pipeline.errors import ClusterError, ConfigError, RecordingError
from pipeline.extract.stage import _run_batch, run_extract
from pipeline.extract.tasks import Settings, markers_task, register_task
from pipeline.import_csv import import_csv
from pipeline.recording.index import index_recording
from pipeline.validate import StudyConfig, validate_file

TIMING = ("fit_s", "ik_query_s")
STUDY = StudyConfig(
    folds=3, orders=(1, 2), partitions=("grid", "tree"), regions=(1, 9), ik_samples_iterative=3
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


# ------------------------------------------------------------------- without a cluster


def test_a_wrong_scheduler_address_fails_within_seconds():
    """Nobody listening at the address: a ClusterError naming it after the connect timeout, not a hang."""
    pytest.importorskip("distributed")
    address = f"tcp://127.0.0.1:{_free_port()}"
    t0 = time.monotonic()
    with pytest.raises(ClusterError, match=f"no Dask scheduler answered at {address} within 2 s"):
        map_tasks(abs, [1, -2], cluster=ClusterConfig(address, connect_timeout_s=2.0))
    assert time.monotonic() - t0 < 6.0


def test_the_cli_reports_a_wrong_scheduler_in_one_line(finger_table, tmp_path, capsys):
    """`softik validate --scheduler` at a dead address exits 1 with one error line, within seconds."""
    pytest.importorskip("distributed")
    address = f"tcp://127.0.0.1:{_free_port()}"
    t0 = time.monotonic()
    code = run(["validate", str(finger_table), "--out", str(tmp_path / "r"), "--selected", str(tmp_path / "s.json"),
                "--scheduler", address, "--quiet"])  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1 and err[0].startswith("error: no Dask scheduler answered")
    assert time.monotonic() - t0 < 15.0
    assert not (tmp_path / "r").exists()


def test_scheduler_addresses_and_limits_are_checked():
    """Not a scheduler URL, or negative retries: ConfigError; an empty scheduler means local."""
    with pytest.raises(ConfigError, match="expected tcp://HOST:PORT"):
        ClusterConfig("localhost:8786")
    with pytest.raises(ConfigError, match="expected tcp://HOST:PORT"):
        ClusterConfig("tcp://localhost")
    with pytest.raises(ConfigError, match="retries"):
        ClusterConfig("tcp://localhost:8786", retries=-1)
    assert cluster_from_params({"scheduler": ""}) is None
    assert cluster_from_params({"scheduler": "tcp://a:1"}, "") is None
    assert cluster_from_params({"scheduler": "", "retries": 5}, "tcp://a:1") == ClusterConfig(
        "tcp://a:1", retries=5
    )


def test_without_distributed_the_error_gives_the_install_command(monkeypatch):
    """dask.distributed not installed: a ClusterError with `pip install 'softik[cluster]'`."""
    monkeypatch.setitem(sys.modules, "distributed", None)
    with pytest.raises(ClusterError, match=r"pip install 'softik\[cluster\]'"):
        map_tasks(abs, [1], cluster=ClusterConfig("tcp://127.0.0.1:8786"))


# ---------------------------------------------------------------------- on a cluster


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """A scheduler and two single-threaded worker processes on 127.0.0.1, random ports."""
    pytest.importorskip("distributed")
    from dask_cluster import LocalDaskCluster

    with LocalDaskCluster(tmp_path_factory.mktemp("dask"), workers=2) as cluster:
        yield cluster


@pytest.fixture(scope="module")
def finger_table(finger_data, tmp_path_factory):
    """The shared real finger data as a shape table."""
    out = tmp_path_factory.mktemp("finger") / "finger.parquet"
    import_csv(finger_data / "alpha.csv", finger_data / "shapes.csv", out)
    return out


@pytest.fixture(scope="module")
def small_recording(tmp_path_factory):
    """Six samples of two frames from one camera, and the extraction settings for it."""
    lens = default_lens()
    refs, rcc, pos = wall_scene()
    alphas = [0.0, 100.0, 200.0, 300.0, 150.0, 50.0]
    frames = [
        [render(lens, to_camera(refs + finger_markers(a), rcc, pos), background_z=0.6, noise_m=0.0005, seed=10 * i + k)
         for k in range(2)]
        for i, a in enumerate(alphas)
    ]  # fmt: skip
    path = tmp_path_factory.mktemp("rec") / "small.mcap"
    write_recording(path, frames, lens, [[a, 0.0] for a in alphas], chunk_size=200_000)
    return path, Settings(finger_sizes={0: 0.008, 1: 0.008, 2: 0.008}, references=tuple(refs))


def test_extract_on_the_cluster_writes_the_same_bytes(dask_cluster, small_recording, tmp_path):
    """Batches read by the workers through a file:// URL give the local run's table, byte for byte."""
    path, settings = small_recording
    local, remote = tmp_path / "local.parquet", tmp_path / "cluster.parquet"
    run_extract(path, local, settings, {"k": 1}, workers=1, batch=2)
    seen: list[tuple[int, int]] = []
    s = run_extract(path.as_uri(), remote, settings, {"k": 1}, batch=2, cluster=ClusterConfig(dask_cluster.address),
                    progress=lambda done, total: seen.append((done, total)))  # fmt: skip
    assert remote.read_bytes() == local.read_bytes()
    assert s.samples_written == 6 and seen[-1] == (6, 6) and len(seen) == 3


def test_a_worker_that_cannot_read_the_recording_names_itself_and_the_path(
    dask_cluster, small_recording, tmp_path
):
    """A recording the workers cannot open: RecordingError naming the worker's address and the path."""
    path, settings = small_recording
    index = index_recording(path)
    regs = register_task(index, settings)
    gone = str(tmp_path / "elsewhere" / "small.mcap")
    tasks = [(markers_task, replace(index, path=gone), 0, 3, settings, regs)]
    with pytest.raises(
        RecordingError, match=rf"on worker tcp://127\.0\.0\.1:\d+: recording '{gone}' not found"
    ):
        map_tasks(_run_batch, tasks, cluster=ClusterConfig(dask_cluster.address))


def test_an_unexpected_failure_is_retried_and_then_reported(dask_cluster, tmp_path):
    """A task failing once is retried and succeeds; one failing every time is a ClusterError."""
    from dask_cluster import always_fail, fail_once

    marker = str(tmp_path / "seen")
    assert map_tasks(fail_once, [marker], cluster=ClusterConfig(dask_cluster.address)) == [marker]
    with pytest.raises(ClusterError, match=r"failed on the cluster .* on every attempt \(2\)"):
        map_tasks(always_fail, [1, 2], cluster=ClusterConfig(dask_cluster.address, retries=1))


def _cv_without_timing(path) -> list[dict[str, str]]:
    return [
        {k: v for k, v in row.items() if k not in TIMING}
        for row in csv.DictReader(io.StringIO(path.read_text()))
    ]


def _selected(path) -> dict:
    doc = json.loads(path.read_text())
    assert not set(TIMING) & set(doc["cv"]["mean"])  # a selection carries no wall-clock figures
    return doc


@pytest.fixture(scope="module")
def local_validate(finger_table, tmp_path_factory):
    """validate of the finger table run locally, inline: the reference for the cluster runs."""
    out = tmp_path_factory.mktemp("local")
    result = validate_file(
        finger_table, out / "report", STUDY, selected=out / "selected.json", workers=1
    )
    return out, result


def _assert_same_outputs(local, remote) -> None:
    assert (local / "report" / "fig5.png").read_bytes() == (
        remote / "report" / "fig5.png"
    ).read_bytes()
    assert _cv_without_timing(local / "report" / "cv.csv") == _cv_without_timing(
        remote / "report" / "cv.csv"
    )
    assert _selected(local / "selected.json") == _selected(remote / "selected.json")


def test_validate_on_the_cluster_matches_the_local_run(
    dask_cluster, finger_table, local_validate, tmp_path
):
    """Finger data: fig5.png and selected.json are identical; cv.csv is, apart from its timing columns."""
    local, a = local_validate
    b = validate_file(finger_table, tmp_path / "report", STUDY, selected=tmp_path / "selected.json",
                      cluster=ClusterConfig(dask_cluster.address))  # fmt: skip
    samples, spline, peers = 3 * 2 * 2 * 2, 3 * 2 * 2, 3 * 2  # (configuration or peer, fold)
    assert a.rows == b.rows == samples + spline + peers and b.workers == 0
    _assert_same_outputs(local, tmp_path)
    assert "on a Dask cluster" in (tmp_path / "report" / "report.md").read_text()


def test_validate_completes_with_the_same_results_when_a_worker_is_killed(
    dask_cluster, finger_table, local_validate, tmp_path
):
    """SIGKILL a worker that is running a task: the scheduler reruns its tasks elsewhere; same outputs."""
    from distributed import Client

    dask_cluster.add_worker()
    dask_cluster.wait_for(3)
    killed: list[str] = []

    def kill_a_busy_worker(done: int, total: int) -> None:
        if killed:
            return
        with Client(dask_cluster.address, timeout=10, set_as_default=False) as client:
            busy = {
                client.scheduler_info()["workers"][a]["name"]
                for a, keys in client.processing().items()
                if keys
            }
        alive = [(f"w{i}", p) for i, p in enumerate(dask_cluster.workers) if p.poll() is None]
        name, proc = next(((n, p) for n, p in alive if n in busy), alive[-1])
        dask_cluster.kill(proc)
        killed.append(name if name in busy else "")

    validate_file(finger_table, tmp_path / "report", STUDY, selected=tmp_path / "selected.json",
                  progress=kill_a_busy_worker, cluster=ClusterConfig(dask_cluster.address))  # fmt: skip
    assert killed and killed[0], "no worker was running a task at the first completion"
    assert sum(p.poll() is not None for p in dask_cluster.workers) == 1
    _assert_same_outputs(local_validate[0], tmp_path)
