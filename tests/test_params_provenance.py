"""Recorded parameters and their hashes are those a fixed commit's code recorded.

tests/data/provenance_e9e52bf.json was written by tests/data/write_provenance.py with the code
of e9e52bf (homing, #16) for tests/data/params_e9e52bf.toml, that commit's params.toml. It
holds the hash of the parameters each stage records, and a tiny recording's metadata and file
hash. Unchanged parameters must give the same bytes, so recordings, tables, models and bundles
made before stay up to date.

It replaced the fixture main wrote at 43780f0, deliberately: homing records something new.
Extract's, fit's, validate's and export's hashes are the same in both; a recording's
``record`` settings gained ``home``, ``home_step``, ``home_resolution``,
``home_threshold_px`` and ``home_tolerance``, its parameters ``[rig.instance] slack``, and the
tiny plan's ``[record]`` table ``home = false`` (its frames show no finger to home from), so
the tiny recording's params hash, spec hash and bytes changed (docs/params.md, "Homing").
"""

from __future__ import annotations

import hashlib
import json

from recording_rig import tiny_params, tiny_rig

from pipeline.config import load_params, params_hash
from pipeline.config.extract import settings_from_params
from pipeline.config.fit import config_from_params, fit_table
from pipeline.config.params import Params
from pipeline.config.validate import validate_config
from pipeline.extract.stage import STAGE_VERSION
from pipeline.models.artifact import fit_provenance
from pipeline.record import record
from pipeline.recording import read_metadata
from pipeline.validate.run import _provenance
from tests.conftest import REPO

BEFORE = json.loads((REPO / "tests" / "data" / "provenance_e9e52bf.json").read_text())
PARAMS = REPO / "tests" / "data" / "params_e9e52bf.toml"


def test_each_stage_records_the_same_params_hash_as_before():
    """extract, fit, validate and export hash the old params as the old code did."""
    p = load_params(PARAMS)
    mode, batch, _, recorded = settings_from_params(p)
    fit = config_from_params(p["fit"])
    study, selection = validate_config(p["validate"], fit)
    extract_hash = params_hash({"stage_version": STAGE_VERSION, "mode": mode, "params": recorded})
    assert {"mode": mode, "batch": batch, "params_sha256": extract_hash} == BEFORE["extract"]
    assert (
        params_hash(fit_provenance("t" * 64, fit, fit_table(p["fit"])))
        == BEFORE["fit"]["provenance_sha256"]
    )
    got = _provenance("t" * 64, study, selection.select_by, selection.orders)["study_sha256"]
    assert got == BEFORE["validate"]["study_sha256"]
    assert params_hash(p["export"]) == BEFORE["export"]["params_sha256"]


def test_a_recording_is_byte_identical_to_one_made_before(tmp_path):
    """A tiny recording of the old params has the old spec hash, metadata and file bytes."""
    out = tmp_path / "tiny.mcap"
    record(Params.of(tiny_params(load_params(PARAMS))), out, rig_factory=tiny_rig)
    meta = read_metadata(out)
    before = BEFORE["record"]
    assert meta["spec_sha256"] == before["spec_sha256"]
    assert params_hash(meta["params"]) == before["params_sha256"]
    assert meta["record"] == before["record"] and meta["plan"] == before["plan"]
    assert hashlib.sha256(out.read_bytes()).hexdigest() == before["file_sha256"]
