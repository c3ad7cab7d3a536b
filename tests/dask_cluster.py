"""A real Dask cluster on 127.0.0.1 for the tests: a scheduler and worker processes.

The scheduler listens on a free port it picks itself (``--port 0``) and publishes its address
in a scheduler file; every worker is a separate ``dask worker`` process without a nanny (so a
killed worker stays dead), with one thread, that imports this checkout's ``pipeline`` (and
the test helpers, so tests can send their own functions).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


class LocalDaskCluster:
    """Scheduler and workers as subprocesses; :meth:`close` (or ``with``) ends them all."""

    def __init__(self, folder: Path, workers: int = 2, timeout_s: float = 60.0) -> None:
        self.folder = folder
        self.timeout_s = timeout_s
        self.env = {
            **os.environ,
            "PYTHONPATH": os.pathsep.join([str(REPO), str(REPO / "tests")]),
            "OMP_NUM_THREADS": "1",
            "MPLBACKEND": "Agg",
        }
        self.workers: list[subprocess.Popen] = []
        file = folder / "scheduler.json"
        self.scheduler = self._spawn(
            "dask_scheduler",
            ["--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file", str(file)],
            "scheduler",
        )
        deadline = time.monotonic() + timeout_s
        while not file.is_file() or not file.read_text().strip():
            if self.scheduler.poll() is not None or time.monotonic() > deadline:
                self.close()
                raise RuntimeError(f"dask scheduler did not start; see {folder}/scheduler.log")
            time.sleep(0.1)
        self.address: str = json.loads(file.read_text())["address"]
        for _ in range(workers):
            self.add_worker()
        self.wait_for(workers)

    def _spawn(self, cli: str, args: list[str], log: str) -> subprocess.Popen:
        out = open(self.folder / f"{log}.log", "wb")  # noqa: SIM115  (the child owns it)
        return subprocess.Popen(
            [sys.executable, "-m", f"distributed.cli.{cli}", *args],
            stdout=out,
            stderr=subprocess.STDOUT,
            env=self.env,
            cwd=REPO,
        )

    def add_worker(self) -> subprocess.Popen:
        """Start one more worker process (one thread, no nanny)."""
        n = len(self.workers)
        proc = self._spawn(
            "dask_worker",
            [
                self.address,
                "--nthreads",
                "1",
                "--no-nanny",
                "--no-dashboard",
                "--host",
                "127.0.0.1",
                "--name",
                f"w{n}",
                "--death-timeout",
                "30",
                "--memory-limit",
                "0",
            ],
            f"worker{n}",
        )
        self.workers.append(proc)
        return proc

    def wait_for(self, n: int) -> None:
        """Block until ``n`` workers are connected to the scheduler."""
        from distributed import Client

        with Client(self.address, timeout=10, set_as_default=False) as client:
            client.wait_for_workers(n, timeout=self.timeout_s)

    def kill(self, proc: subprocess.Popen) -> None:
        """SIGKILL a worker: it dies mid-task, without saying goodbye to the scheduler."""
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)

    def close(self) -> None:
        """Shut the scheduler and its workers down, then end any process that is left."""
        procs = [*self.workers, self.scheduler]
        if self.scheduler.poll() is None and getattr(self, "address", None):
            from distributed import Client

            try:
                with Client(self.address, timeout=5, set_as_default=False) as client:
                    client.shutdown()
            except (OSError, TimeoutError):
                pass
        deadline = time.monotonic() + 5
        for proc in procs:
            try:
                proc.wait(max(deadline - time.monotonic(), 0.1))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)

    def __enter__(self) -> LocalDaskCluster:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def fail_once(marker: str) -> str:
    """A task that fails unexpectedly (OSError) the first time it runs, then succeeds."""
    if not os.path.exists(marker):
        open(marker, "w").close()
        raise OSError(f"flaky share: {marker} was not there yet")
    return marker


def always_fail(x: int) -> int:
    """A task with a bug: it fails on every attempt."""
    return x // 0
