"""Simulator ground truth cannot reach extraction: its modules never import the simulator."""

from __future__ import annotations

import json
import subprocess
import sys

from tests.conftest import REPO

TRUTH = [
    "pipeline.rig.finger",
    "pipeline.rig.statics",
    "pipeline.rig.rod",
    "pipeline.rig._shooting",
    "pipeline.rig.instance",
    "pipeline.rig.spec",
    "pipeline.rig.markers",
    "pipeline.rig.motors",
]


def test_extract_modules_do_not_import_the_simulator():
    """Importing every extract module, the extract command and the recording format it reads through loads no simulator module."""
    modules = sorted(
        f"pipeline.extract.{p.stem}"
        for p in (REPO / "pipeline" / "extract").glob("*.py")
        if p.stem != "__init__"
    )
    code = (
        "import importlib, json, sys\n"
        f"for m in {modules + ['pipeline.cli.extract', 'pipeline.recording.layout', 'pipeline.recording.images']!r}: importlib.import_module(m)\n"
        "print(json.dumps(sorted(sys.modules)))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=True,
        env={"PYTHONPATH": str(REPO), "PATH": ""},
    )
    loaded = set(json.loads(out.stdout.strip().splitlines()[-1]))
    assert "pipeline.extract.stage" in loaded
    assert sorted(loaded & set(TRUTH)) == []
