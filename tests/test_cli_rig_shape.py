"""`softik rig shape`: the finger's state on the command line, and its errors."""

from __future__ import annotations

import json

import pytest

from pipeline.cli import run


def _shape(params_file, *args: str) -> int:
    """Run `softik --params FILE rig shape ARGS...` and return its exit code."""
    return run(["--params", str(params_file), "rig", "shape", *args])


def test_json_output_has_markers_tip_tensions_and_units(capsys, params_file):
    """`--json` prints one object with alpha, markers by id, tip, tensions and units."""
    assert _shape(params_file, "--alpha", "300,0", "--json") == 0
    out = json.loads(capsys.readouterr().out)
    assert out["alpha"] == [300, 0]
    assert sorted(out["markers"], key=int) == [str(i) for i in range(6)]
    assert all(len(xyz) == 3 for xyz in out["markers"].values())
    assert len(out["tip"]) == 3 and len(out["tensions"]) == 2 and out["tensions"][0] > 0
    assert out["units"]["markers"] == "m"


def test_seed_picks_the_robot_instance(capsys, params_file):
    """Different seeds give different robots for the same command."""
    tips = []
    for seed in ("1", "2"):
        assert _shape(params_file, "--alpha", "300,0", "--seed", seed, "--json") == 0
        tips.append(json.loads(capsys.readouterr().out)["tip"])
    assert tips[0] != tips[1]


def test_table_output_lists_every_marker(capsys, params_file):
    """The default output is a table with one line per marker."""
    assert _shape(params_file, "--alpha", "0,300") == 0
    out = capsys.readouterr().out
    assert "tensions [N]" in out and "tip [mm]" in out
    assert sum(line.split()[0].isdigit() for line in out.splitlines() if line.strip()) == 6


@pytest.mark.parametrize(
    ("alpha", "message"),
    [
        ("5000,0", "outside its limits"),
        ("300", "needs 2 motor positions"),
        ("300,0,0", "needs 2 motor positions"),
        ("300,x", "comma-separated numbers"),
        ("300.5,0", "whole steps"),
    ],
)
def test_bad_alpha_is_one_line_error_exit_1(capsys, params_file, alpha, message):
    """Out-of-limit, wrong-count or malformed alpha gives one line on stderr and exit code 1."""
    assert _shape(params_file, "--alpha", alpha) == 1
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and message in err


def test_plot_option_writes_a_png(params_file, tmp_path):
    """`--plot` draws the shape to a PNG file."""
    out = tmp_path / "shape.png"
    assert _shape(params_file, "--alpha", "600,-600", "--plot", str(out)) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
