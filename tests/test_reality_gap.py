"""The reality-gap sweep: scaled instances, its configuration, and its plot."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.config import load_params
from pipeline.config.evaluate import INSTANCE_SPREADS, gap_config, scaled_instance
from pipeline.config.params import Params
from pipeline.errors import ConfigError
from pipeline.evaluate.gap import GAP_METHODS, gap_png
from pipeline.rig.finger import load_finger


def test_scale_multiplies_every_deviation_and_keeps_seed_and_slack(params_file):
    """Scale c multiplies each manufacturing half-range by c; seed, segments and slack stay; the plan is the gap's."""
    params = load_params(params_file)
    cfg = gap_config(params["evaluate"]["gap"])
    inst = params["rig"]["instance"]
    for c in (0.0, 0.5, 2.0):
        p = scaled_instance(Params.of(params), c, cfg).tables()
        got = p["rig"]["instance"]
        assert all(got[k] == pytest.approx(inst[k] * c) for k in INSTANCE_SPREADS)
        assert (got["seed"], got["stiffness_segments"], got["slack"]) == (
            inst["seed"], inst["stiffness_segments"], inst["slack"]
        )  # fmt: skip
        assert (p["record"]["grid"], p["record"]["random"]) == (cfg.grid, cfg.random)
        assert p["evaluate"]["targets"] == cfg.targets and "gap" not in p["evaluate"]
    assert params["rig"]["instance"] == inst  # the caller's params are untouched


def test_scale_zero_is_the_nominal_design(params_file):
    """At scale 0 the simulated instance is its nominal spec, with the default slack still to home."""
    params = load_params(params_file)
    p = scaled_instance(Params.of(params), 0.0, gap_config(params["evaluate"]["gap"]))
    truth = load_finger(p.rig).ground_truth
    for name in ("young", "tendon_offsets", "rest_curvature", "mount_rotation", "mount_position"):
        np.testing.assert_allclose(getattr(truth.actual, name), getattr(truth.nominal, name))
    np.testing.assert_array_equal(truth.taut, load_finger(Params.of(params).rig).ground_truth.taut)


def test_gap_config_refuses_bad_values_in_one_line():
    """Decreasing or negative scales, a one-level plan and unknown keys are ConfigErrors."""
    for bad in ({"scales": [1.0, 0.5]}, {"scales": [-1.0]}, {"grid": 1}, {"regions": 0}, {"x": 1}):
        with pytest.raises(ConfigError, match=r"\[evaluate.gap\]") as e:
            gap_config(bad)
        assert "\n" not in str(e.value)


def test_gap_plot_is_a_deterministic_png():
    """The same rows give the same PNG bytes (no timestamp in the file)."""
    stats = {"mean": 0.2, "median": 0.1, "p95": 0.5, "max": 0.9}
    rows = [
        {
            "scale": c,
            "methods": {m: {"label": m, "tip_mm": stats, "shape_mm": stats} for m in GAP_METHODS},
        }
        for c in (0.0, 1.0)
    ]
    a, b = gap_png({"rows": rows}), gap_png({"rows": rows})
    assert a[:8] == b"\x89PNG\r\n\x1a\n" and a == b


def _fake_chain(params, scale, cfg, root, out, quiet, workers=None):
    """A scale's row without its chain: which process ran it, and with how many extract workers."""
    import os
    import time

    time.sleep(0.3 if scale == cfg.scales[0] else 0.0)  # the first scale finishes last
    s = {"mean": scale, "median": scale, "p95": scale, "max": scale}
    methods = {m: {"label": m, "tip_mm": s, "shape_mm": s} for m in GAP_METHODS}
    return {"scale": scale, "pid": os.getpid(), "workers": workers, "methods": methods}


def test_scales_run_side_by_side_and_come_back_in_scale_order(tmp_path, monkeypatch, params_file):
    """With two workers each scale runs in a worker process, extraction inline; rows keep the scale order."""
    import json
    import os

    from pipeline.evaluate import gap

    monkeypatch.setattr(gap, "_chain", _fake_chain)  # forked workers inherit it
    params = load_params(params_file)
    params["compute"] = {**params.get("compute", {}), "workers": 2}
    result = gap.reality_gap(Params.of(params), tmp_path / "reports", root=tmp_path)
    scales = list(gap_config(params["evaluate"]["gap"]).scales)
    assert [r["scale"] for r in result.rows] == scales
    assert {r["workers"] for r in result.rows} == {1}
    pids = {r["pid"] for r in result.rows}
    assert len(pids) == 2 and os.getpid() not in pids
    assert json.loads(result.json.read_text())["rows"] == result.rows
