"""Recorded parameters and their hashes are those of the code before pipeline/config existed.

tests/data/provenance_fc50c3a.json was written by main at fc50c3a (before the parameters were
declared in pipeline/config/keys.py)
for that commit's params.toml (tests/data/params_fc50c3a.toml): the hash of the parameters
each stage records, and a tiny recording's metadata and file hash. Unchanged parameters must
give the same bytes, so recordings, tables, models and bundles made before stay up to date.
"""

from __future__ import annotations

import hashlib
import json

from recording_rig import tiny_params, tiny_rig

from pipeline.config import load_params, params_hash
from pipeline.extract.config import settings_from_params
from pipeline.extract.stage import STAGE_VERSION
from pipeline.models.artifact import config_from_params, fit_provenance
from pipeline.record import record
from pipeline.recording import read_metadata
from pipeline.validate import validate_config
from pipeline.validate.run import _provenance
from tests.conftest import REPO

BEFORE = json.loads((REPO / "tests" / "data" / "provenance_fc50c3a.json").read_text())
PARAMS = REPO / "tests" / "data" / "params_fc50c3a.toml"


def test_each_stage_records_the_same_params_hash_as_before():
    """extract, fit, validate and export hash the old params as the old code did."""
    p = load_params(PARAMS)
    mode, batch, _, recorded = settings_from_params(p)
    fit = config_from_params(p["fit"])
    study, selection = validate_config(p["validate"], fit)
    extract_hash = params_hash({"stage_version": STAGE_VERSION, "mode": mode, "params": recorded})
    assert {"mode": mode, "batch": batch, "params_sha256": extract_hash} == BEFORE["extract"]
    assert (
        params_hash(fit_provenance("t" * 64, fit, p["fit"])) == BEFORE["fit"]["provenance_sha256"]
    )
    got = _provenance("t" * 64, study, selection.select_by, selection.orders)["study_sha256"]
    assert got == BEFORE["validate"]["study_sha256"]
    assert params_hash(p["export"]) == BEFORE["export"]["params_sha256"]


def test_a_recording_is_byte_identical_to_one_made_before(tmp_path):
    """A tiny recording of the old params has the old spec hash, metadata and file bytes."""
    out = tmp_path / "tiny.mcap"
    record(tiny_params(load_params(PARAMS)), out, rig_factory=tiny_rig)
    meta = read_metadata(out)
    before = BEFORE["record"]
    assert meta["spec_sha256"] == before["spec_sha256"]
    assert params_hash(meta["params"]) == before["params_sha256"]
    assert meta["record"] == before["record"] and meta["plan"] == before["plan"]
    assert hashlib.sha256(out.read_bytes()).hexdigest() == before["file_sha256"]
