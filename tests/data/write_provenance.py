"""Write the provenance fixture that tests/test_params_provenance.py compares against.

Run it with the code of the commit the fixture is named after (before a change that must not
alter what stages record), never with the code under test:

    git archive COMMIT | tar -x -C /tmp/old
    cp tests/data/write_provenance.py /tmp/old/tests/data/
    cd /tmp/old && PYTHONPATH=.:tests python tests/data/write_provenance.py PARAMS OUT.json

It records, for ``PARAMS``, the hash of the parameters each of extract, fit, validate and
export records, and a tiny recording's metadata and file hash (tests/recording_rig.py).
"""

from __future__ import annotations

import hashlib
import json
import sys
import tempfile
from pathlib import Path

from recording_rig import tiny_params, tiny_rig

from pipeline.config import load_params, params_hash
from pipeline.extract.stage import STAGE_VERSION
from pipeline.models.artifact import fit_provenance
from pipeline.record import record
from pipeline.recording import read_metadata
from pipeline.validate.run import _provenance

try:  # the parsers live in pipeline/config/ since a91dc35
    from pipeline.config.extract import settings_from_params
    from pipeline.config.fit import config_from_params
    from pipeline.config.validate import validate_config
except ImportError:  # the code of 43780f0 and before
    from pipeline.extract.config import settings_from_params  # type: ignore[no-redef]

    from pipeline.models.artifact import config_from_params  # type: ignore[no-redef]
    from pipeline.validate import validate_config  # type: ignore[no-redef]

try:  # stages take a pipeline.config.Params, and fit a FitTable, since 0429043
    from pipeline.config.fit import fit_table
    from pipeline.config.params import Params

    handed, fit_handed = Params.of, fit_table
except ImportError:  # the code before: the parsed dicts themselves
    handed = fit_handed = lambda tables: tables  # noqa: E731


def provenance(params_file: Path) -> dict:
    """What each stage records for ``params_file``, as the fixture stores it."""
    p = load_params(params_file)
    mode, batch, _, recorded = settings_from_params(p)
    fit = config_from_params(p["fit"])
    study, selection = validate_config(p["validate"], fit)
    out = {
        "extract": {
            "mode": mode,
            "batch": batch,
            "params_sha256": params_hash(
                {"stage_version": STAGE_VERSION, "mode": mode, "params": recorded}
            ),
        },
        "fit": {
            "provenance_sha256": params_hash(fit_provenance("t" * 64, fit, fit_handed(p["fit"])))
        },
        "validate": {
            "study_sha256": _provenance("t" * 64, study, selection.select_by, selection.orders)[
                "study_sha256"
            ]
        },
        "export": {"params_sha256": params_hash(p["export"])},
    }
    with tempfile.TemporaryDirectory() as tmp:
        rec = Path(tmp) / "tiny.mcap"
        record(handed(tiny_params(p)), rec, rig_factory=tiny_rig)
        meta = read_metadata(rec)
        out["record"] = {
            "spec_sha256": meta["spec_sha256"],
            "params_sha256": params_hash(meta["params"]),
            "record": meta["record"],
            "plan": meta["plan"],
            "file_sha256": hashlib.sha256(rec.read_bytes()).hexdigest(),
        }
    return out


if __name__ == "__main__":
    Path(sys.argv[2]).write_text(
        json.dumps(provenance(Path(sys.argv[1])), indent=1, sort_keys=True) + "\n"
    )
