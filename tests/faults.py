"""Shared helpers of the fault tests (tests/test_faults_*.py): small artifacts and injected faults."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import numpy as np
from model_problems import data_for, grid_alpha, polynomial_shapes

from pipeline.models import FitConfig, fit_model
from pipeline.recording.layout import MAGIC
from pipeline.table import make_table, write_table


def small_table(path: Path) -> Path:
    """A 99-sample shape table of two markers (second-order polynomial shapes)."""
    alpha = grid_alpha(11, 9)
    shapes = polynomial_shapes(alpha, 2) + np.random.default_rng(1).normal(
        scale=1e-4, size=(len(alpha), 6)
    )
    write_table(path, make_table(alpha, shapes, [0, 1]))
    return path


def small_model(path: Path) -> Path:
    """A first-order tree model of 4 regions, saved where ``fit`` would save it."""
    alpha = grid_alpha(11, 9)
    model = fit_model(
        data_for(alpha, polynomial_shapes(alpha, 2)),
        FitConfig(order=1, partition="tree", regions=4),
    )
    model.save(path, {"table_sha256": "0" * 64})
    return path


def fake_recording(path: Path) -> bytes:
    """Bytes that start like an MCAP file, written read-only at ``path`` (as record leaves them)."""
    data = MAGIC + os.urandom(2000)
    path.write_bytes(data)
    path.chmod(0o444)
    return data


def disk_full(monkeypatch, after: int = 0) -> None:
    """Make ``os.replace`` raise ENOSPC after ``after`` successful calls (a disk that fills up)."""
    real = os.replace
    calls = {"n": 0}

    def replace(src, dst, *a, **k):
        calls["n"] += 1
        if calls["n"] > after:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(src, dst, *a, **k)

    monkeypatch.setattr(os, "replace", replace)


def temporaries(folder: Path) -> list[str]:
    """Names of the temporary files left in ``folder``."""
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))
