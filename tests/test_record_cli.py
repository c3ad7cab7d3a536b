"""`softik record` end to end on the virtual rig: finger, rendered cameras (small frames), virtual board."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from pipeline.cli import run
from pipeline.config import load_params
from pipeline.config.record import sweep_box
from pipeline.record.plan import build_plan
from pipeline.recording import decode_image, message_counts, read_metadata


@pytest.fixture(scope="module")
def small_params(params_file, tmp_path_factory):
    """The checkout's params with 320x240 cameras."""
    text = params_file.read_text()
    assert "width = 640\nheight = 480\n" in text
    path = tmp_path_factory.mktemp("params") / "params.toml"
    path.write_text(text.replace("width = 640\nheight = 480\n", "width = 320\nheight = 240\n", 1))
    return path


@pytest.fixture(scope="module")
def recorded(small_params, tmp_path_factory):
    """A 3x3-grid, one-camera recording made through the CLI."""
    out = tmp_path_factory.mktemp("raw") / "tiny.mcap"
    argv = [
        "--params",
        str(small_params),
        "record",
        "--out",
        str(out),
        "--grid",
        "3",
        "--random",
        "1",
        "--cameras",
        "1",
        "--quiet",
    ]
    assert run(argv) == 0
    return out, argv


def test_cli_records_the_virtual_finger_and_a_rerun_is_up_to_date(recorded, capsys):
    """The CLI writes every topic; running it again prints that the recording is up to date."""
    out, argv = recorded
    counts = message_counts(out)
    assert (
        counts["/cam0/color/image_raw"] == 10
        and counts["/cam0/aligned_depth_to_color/image_raw"] == 10
    )
    assert counts["/softik/sample"] == 20 and "/cam1/color/image_raw" not in counts
    capsys.readouterr()
    assert run(argv) == 0
    assert "is up to date (10 samples" in capsys.readouterr().out


def test_recorded_depth_sees_the_finger_move(recorded):
    """Depth frames decode at the configured size and change between a straight and a bent finger."""
    out, _ = recorded
    with open(out, "rb") as fh:
        depth = [
            decode_image(s.name, m.data)
            for s, c, m in make_reader(fh).iter_messages(
                topics=["/cam0/aligned_depth_to_color/image_raw"]
            )
        ]
    assert depth[0].shape == (240, 320) and depth[0].dtype == np.uint16
    assert np.count_nonzero(depth[0] != depth[8]) > 500


def test_settled_state_equals_the_plan_and_metadata_names_the_instance(recorded, small_params):
    """Logged settled positions equal the commanded plan; the metadata names the robot and noise seeds."""
    out, _ = recorded
    with open(out, "rb") as fh:
        states = [
            json.loads(m.data)
            for _, _, m in make_reader(fh).iter_messages(topics=["/softik/motors/state"])
        ]
    meta = read_metadata(out)
    params = load_params(small_params)
    assert meta["seed"] == {
        "robot": params["rig"]["instance"]["seed"],
        "noise": params["cameras"]["seed"],
    }
    assert [s["positions"] for s in states[:5]] == [  # from home up to max_steps
        [0, 0],
        [0, 500],
        [0, 1000],
        [500, 1000],
        [500, 500],
    ]
    assert not any(s["moving"] for s in states)


def test_cli_refuses_an_out_of_limit_sweep_with_one_line(small_params, tmp_path, capsys):
    """A sweep beyond the motor limits exits 1 with a one-line error and writes nothing."""
    text = small_params.read_text().replace("sweep_max = []", "sweep_max = [1000, 5000]")
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    assert run(["--params", str(bad), "record", "--out", str(tmp_path / "x.mcap"), "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert (
        len(err) == 1 and err[0].startswith("error: plan sample") and "outside its limits" in err[0]
    )
    assert not (tmp_path / "x.mcap").exists() and not (tmp_path / "x.mcap.parts").exists()


def test_cli_sobol_recording_resumes_after_a_kill(small_params, tmp_path, capsys):
    """`softik record --quiet` with plan = "sobol", SIGKILLed mid-run, resumes and visits the plan once."""
    text = small_params.read_text()
    assert "\nplan_seed = 0\n" in text
    sobol = tmp_path / "sobol.toml"
    sobol.write_text(
        text.replace("\nplan_seed = 0\n", '\nplan_seed = 0\nplan = "sobol"\nbudget = 6\n', 1)
    )
    out = tmp_path / "sobol.mcap"
    argv = ["--params", str(sobol), "record", "--out", str(out), "--random", "1"]
    argv += ["--cameras", "1", "--quiet"]
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1])}
    proc = subprocess.Popen([sys.executable, "-m", "pipeline.cli", *argv], env=env)
    parts = out.with_name(out.name + ".parts")
    deadline = time.monotonic() + 120
    while not list(parts.glob("sample-*.mcap")) and time.monotonic() < deadline:
        if proc.poll() is not None:
            break
        time.sleep(0.01)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    kept = len(list(parts.glob("sample-*.mcap")))
    assert 1 <= kept < 7 and not out.exists()
    capsys.readouterr()
    assert run(argv) == 0
    assert f"recorded {7 - kept} samples, {kept} resumed" in capsys.readouterr().out
    with open(out, "rb") as fh:
        starts = [
            json.loads(m.data)
            for _, ch, m in make_reader(fh).iter_messages(topics=["/softik/sample"])
            if json.loads(m.data)["event"] == "start"
        ]
    meta = read_metadata(out)
    p = load_params(sobol)
    board, rec = p["rig"]["motors"], p["record"]
    lo, hi = sweep_box(board["min_steps"], board["max_steps"], rec["sweep_min"], (), rec["home"])
    want = build_plan(lo, hi, 19, 1, 0, "sobol", 6)  # from home by default
    assert [s["alpha"] for s in starts] == want.alpha.tolist()
    assert meta["plan"]["kind"] == "sobol" and meta["plan"]["sha256"] == want.sha256()
