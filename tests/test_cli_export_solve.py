"""`softik export` and `softik solve` on the command line."""

from __future__ import annotations

import json

import pytest

from pipeline._io import sha256_file
from pipeline.cli import run


def export(params_file, selection, out) -> int:
    """Run `softik export --model SELECTION --out OUT` and return its exit code."""
    return run(
        ["--params", str(params_file), "export", "--model", str(selection), "--out", str(out)]
    )


@pytest.fixture(scope="module")
def finger_bundle(tmp_path_factory, finger_data, params_file):
    """A bundle exported through the CLI from selected.json naming the finger table."""
    root = tmp_path_factory.mktemp("cli")
    table = root / "data" / "shapes" / "finger.parquet"
    assert (
        run(
            [
                "import-csv",
                "--alpha",
                str(finger_data / "alpha.csv"),
                "--shapes",
                str(finger_data / "shapes.csv"),
                "--out",
                str(table),
            ]
        )
        == 0
    )
    selected = root / "models" / "selected.json"
    selected.parent.mkdir(parents=True)
    selected.write_text(
        json.dumps(
            {
                "schema": "softik.selected",
                "schema_version": 1,
                "table": str(table),
                "table_sha256": sha256_file(table),
                "fit": {"order": 1, "partition": "tree", "regions": 20},
                "cv": {"mean": 1.5},
            }
        )
    )
    out = root / "models" / "ik_bundle.npz"
    assert export(params_file, selected, out) == 0
    return out


def test_export_from_selection_then_up_to_date(finger_bundle, params_file, tmp_path, capsys):
    """Exporting the same selection again reports it is up to date and keeps the validation figures."""
    selected = finger_bundle.parent / "selected.json"
    capsys.readouterr()
    assert export(params_file, selected, finger_bundle) == 0
    assert "up to date" in capsys.readouterr().out
    from pipeline.runtime import IKBundle

    prov = IKBundle.load(finger_bundle).manifest["provenance"]
    assert prov["validation"] == {"cv": {"mean": 1.5}} and prov["source"]["kind"] == "selection"


def test_solve_tip_prints_alpha_and_residual(finger_bundle, capsys):
    """`softik solve --tip` prints α, the residual and the status; --json is machine-readable."""
    assert run(["solve", str(finger_bundle), "--tip", "-0.13,0.025,0.59"]) == 0
    text = capsys.readouterr().out
    assert "alpha [steps]:" in text and "residual [mm]:" in text
    assert run(["solve", str(finger_bundle), "--tip", "-0.13,0.025,0.59", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["alpha"]) == 2 and out["status"] in ("optimal", "outside_workspace")
    assert out["residual_mm"]["0"] is None and out["residual_mm"]["2"] >= 0


def test_solve_goal_file_with_markers(finger_bundle, tmp_path, capsys):
    """A goal file naming markers is solved; a goal file with a wrong length is one error line."""
    goal = tmp_path / "goal.json"
    goal.write_text(
        json.dumps({"markers": {"1": [-0.10, 0.05, 0.596], "2": [-0.13, 0.025, 0.589]}})
    )
    assert run(["solve", str(finger_bundle), "--goal", str(goal), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["residual_mm"]["0"] is None
    goal.write_text(json.dumps({"goal": [0.0, 0.1]}))
    assert run(["solve", str(finger_bundle), "--goal", str(goal)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and "9 entries" in err[0]


def test_solve_refuses_a_broken_bundle(tmp_path, capsys):
    """A file that is not a bundle gives one error line and exit code 1."""
    bad = tmp_path / "x.npz"
    bad.write_bytes(b"PK\x03\x04 not really")
    assert run(["solve", str(bad), "--tip", "0,0,0.5"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not a valid .npz" in err[0]


def test_export_refuses_a_selection_whose_table_changed(
    finger_bundle, params_file, tmp_path, capsys
):
    """A selection whose table no longer matches its recorded sha256 is one error line."""
    doc = json.loads((finger_bundle.parent / "selected.json").read_text())
    doc["table_sha256"] = "0" * 64
    sel = tmp_path / "models" / "selected.json"
    sel.parent.mkdir()
    sel.write_text(json.dumps(doc))
    assert export(params_file, sel, tmp_path / "b.npz") == 1
    assert "changed since validate" in capsys.readouterr().err
