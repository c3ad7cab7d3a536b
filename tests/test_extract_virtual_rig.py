"""softik extract on a real (virtual-rig) recording made by the recorder, graded by simulator truth."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.cli import run
from pipeline.config import load_params
from pipeline.config.params import Params
from pipeline.table import read_table


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, params_file):
    """Five samples (2x2 grid + 1 random) seen by two virtual cameras, recorded by softik record."""
    from pipeline.record.recorder import record

    params = load_params(params_file)
    params["record"] = {**params["record"], "chunk_size": 1 << 20}  # several chunks, to cut between
    out = tmp_path_factory.mktemp("rig") / "small.mcap"
    record(Params.of(params), out, grid=2, random=1, cameras=2, quiet=True)
    return params, out


@pytest.fixture(scope="module")
def extracted(recorded, tmp_path_factory):
    """The recording's shape table, written by the CLI, and the CLI's exit code."""
    _, rec = recorded
    out = tmp_path_factory.mktemp("shapes") / "small.parquet"
    code = run(["extract", str(rec), "--out", str(out), "--quiet", "--workers", "2"])
    return code, out


def test_marker_positions_match_simulator_truth(recorded, extracted):
    """Every marker of every sample lies within 0.5 mm of the simulator's (median under 0.2 mm)."""
    from pipeline.rig.finger import load_finger

    params, _ = recorded
    code, out = extracted
    assert code == 0
    table = read_table(out)
    finger = load_finger(Params.of(params).rig)
    ids = table.marker_ids
    truth = np.array([[finger.solve(a).marker(i).center for i in ids] for a in table.alpha])
    err = np.linalg.norm(table.shapes.reshape(truth.shape) - truth, axis=2)
    assert table.n_samples == 5 and (table.counts > 0).all()
    assert np.median(err) < 2e-4 and err.max() < 5e-4


def test_camera_registration_matches_the_true_poses(recorded, extracted):
    """Each camera's estimated pose is within 1 mm and 0.3 degrees of the configured one."""
    from pipeline.rig.camera_setup import load_cameras

    params, _ = recorded
    table = read_table(extracted[1])
    cams = load_cameras(Params.of(params).replace("cameras", count=2).cameras)
    regs = table.metadata["calibration"]["cameras"]
    assert [r["camera"] for r in regs] == ["cam0", "cam1"]
    for reg, cam in zip(regs, cams, strict=True):
        assert np.linalg.norm(np.array(reg["position_m"]) - cam.pose.position) < 1e-3
        r = np.array(reg["rotation"]).T @ cam.pose.rotation
        assert np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1))) < 0.3
        assert reg["reprojection_rms_px"] < 0.5


def test_the_table_records_its_sources(recorded, extracted):
    """Metadata: cube frame, metres, s0 from the alpha = 0 sample, the recording's sha256, params."""
    from pipeline._io import sha256_file

    table = read_table(extracted[1])
    meta = table.metadata
    assert meta["frame"] == "cube" and meta["units"]["position"] == "m"
    assert meta["source"]["sha256"] == sha256_file(recorded[1])
    assert meta["params"]["values"]["extract"]["mode"] == "markers"
    zero = np.flatnonzero(np.abs(table.alpha).sum(axis=1) == 0)
    if zero.size:
        np.testing.assert_allclose(table.s0, table.shapes[zero].mean(axis=0))
    assert table.split.tolist().count("random") == 1


def test_a_second_run_says_up_to_date(recorded, extracted, capsys):
    """Running extract again on the same recording and params changes nothing."""
    _, rec = recorded
    before = extracted[1].read_bytes()
    assert run(["extract", str(rec), "--out", str(extracted[1]), "--quiet"]) == 0
    assert "up to date" in capsys.readouterr().out
    assert extracted[1].read_bytes() == before


def test_centerline_mode_follows_the_backbone(recorded, tmp_path):
    """Centerline stations lie within 4 mm of the simulator backbone at equal arc length (median 2 mm).

    The fitted curve ends where the data end, 1-3 mm short of the tip (the silhouette's
    depth pixels are invalid), which shrinks the station spacing by up to 3 %.
    """
    from pipeline.rig.finger import load_finger

    params, rec = recorded
    out = tmp_path / "cl.parquet"
    assert (
        run(
            [
                "extract",
                str(rec),
                "--out",
                str(out),
                "--mode",
                "centerline",
                "--quiet",
                "--workers",
                "1",
            ]
        )
        == 0
    )
    table = read_table(out)
    k = len(table.marker_ids)
    finger = load_finger(Params.of(params).rig)
    errs = []
    for a, shape in zip(table.alpha, table.shapes, strict=True):
        st = finger.solve(a)
        seg = np.linalg.norm(np.diff(st.positions, axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        t = np.linspace(0, arc[-1], k)
        truth = np.stack([np.interp(t, arc, st.positions[:, c]) for c in range(3)], axis=1)
        errs.append(np.linalg.norm(shape.reshape(k, 3) - truth, axis=1))
    assert np.max(errs) < 4e-3 and np.median(errs) < 2e-3, np.round(np.array(errs) * 1e3, 2)


def test_cli_nothing_usable_is_exit_1(recorded, tmp_path, capsys):
    """A recording cut inside its first chunk: exit 1 with a message saying nothing is usable."""
    _, rec = recorded
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(rec.read_bytes()[:50_000])
    assert run(["extract", str(cut), "--out", str(tmp_path / "o.parquet"), "--quiet"]) == 1
    assert "nothing usable" in capsys.readouterr().err


def test_cli_bad_input_is_one_line_and_exit_1(tmp_path, capsys):
    """A file that is not MCAP: exit 1, one 'error:' line naming the problem, no traceback."""
    bad = tmp_path / "x.mcap"
    bad.write_bytes(b"not an mcap file at all" * 4)
    assert run(["extract", str(bad), "--out", str(tmp_path / "o.parquet"), "--quiet"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error:") and "not an MCAP file" in err[0]
    assert not (tmp_path / "o.parquet").exists()


def test_cli_truncated_recording_warns_and_exits_0(recorded, tmp_path, capsys):
    """A recording cut in half: the complete samples are written, the loss is a warning, exit 0."""
    _, rec = recorded
    cut = tmp_path / "cut.mcap"
    data = rec.read_bytes()
    cut.write_bytes(data[: len(data) * 6 // 10])
    assert (
        run(
            ["extract", str(cut), "--out", str(tmp_path / "o.parquet"), "--quiet", "--workers", "1"]
        )
        == 0
    )
    captured = capsys.readouterr()
    assert "warning:" in captured.err and "planned samples are not in the recording" in captured.err
    assert 0 < read_table(tmp_path / "o.parquet").n_samples < 5
