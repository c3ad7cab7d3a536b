"""softik fit: the model artifact from a shape table, idempotent and deterministic."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from pipeline.cli import run
from pipeline.import_csv import import_csv
from pipeline.runtime.model import LocalPolyModel


@pytest.fixture(scope="module")
def finger_table(finger_data, tmp_path_factory):
    """The shared finger data as a shape table."""
    out = tmp_path_factory.mktemp("shapes") / "finger.parquet"
    import_csv(finger_data / "alpha.csv", finger_data / "shapes.csv", out)
    return out


def test_fit_writes_the_same_bytes_and_then_is_up_to_date(finger_table, tmp_path, capsys):
    """Two fits give identical files; a third run with unchanged inputs does nothing."""
    args = ["fit", str(finger_table), "--order", "1", "--partition", "kmeans", "--regions", "12"]
    assert run([*args, "--out", str(tmp_path / "a.npz")]) == 0
    assert run([*args, "--out", str(tmp_path / "b.npz")]) == 0
    assert (tmp_path / "a.npz").read_bytes() == (tmp_path / "b.npz").read_bytes()
    assert run([*args, "--out", str(tmp_path / "a.npz")]) == 0
    assert "up to date" in capsys.readouterr().out
    model, manifest = LocalPolyModel.load(tmp_path / "a.npz")
    assert model.n_regions == 12 and manifest["fit"]["partition"] == "kmeans"
    assert len(manifest["table_sha256"]) == 64 and manifest["units"]["position"] == "m"
    assert sum(manifest["region_samples"]) == 736


def test_fit_grid_shape_and_bad_choices(finger_table, tmp_path, capsys):
    """--regions 7x7 gives a 7 x 7 grid; an unknown partition is one error line."""
    out = tmp_path / "g.npz"
    assert (
        run(
            ["fit", str(finger_table), "--partition", "grid", "--regions", "7x7", "--out", str(out)]
        )
        == 0
    )
    model, _ = LocalPolyModel.load(out)
    assert model.partition.grid_shape.tolist() == [7, 7]
    assert (
        run(["fit", str(finger_table), "--partition", "hex", "--out", str(tmp_path / "h.npz")]) == 1
    )
    assert "unknown partition 'hex'" in capsys.readouterr().err


def test_runtime_model_imports_numpy_only():
    """Importing the runtime model pulls in no scipy, scikit-learn, pyarrow or Typer."""
    code = (
        "import sys, pipeline.runtime.model, pipeline.runtime.partition;"
        "bad=[m for m in ('scipy','sklearn','pyarrow','typer','osqp','cv2') if m in sys.modules];"
        "print(bad)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_fitted_finger_model_beats_a_global_linear_one(finger_table):
    """On the real finger data, 40 first-order k-means regions fit far closer than one."""
    from pipeline.models import FitConfig, FitData, fit_model
    from pipeline.table import read_table

    data = FitData.from_table(read_table(finger_table))
    rms = []
    for regions in (1, 40):
        model = fit_model(data, FitConfig(order=1, partition="kmeans", regions=regions))
        err = np.linalg.norm((model.predict(data.alpha) - data.shapes).reshape(-1, 3, 3), axis=2)
        rms.append(float(np.sqrt((err**2).mean())))
    assert rms[1] < rms[0] / 2
