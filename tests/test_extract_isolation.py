"""Simulator ground truth cannot reach extraction: it depends on the camera interface only."""

from __future__ import annotations

import json
import subprocess
import sys

from tests.conftest import REPO


def test_extract_depends_on_the_camera_interface_not_the_simulator(params_file):
    """Importing every extract and recording-format module and the extract command, and reading
    the extraction settings, loads ``pipeline.cameras`` and no module of ``pipeline.rig``."""
    modules = sorted(
        f"pipeline.{package}.{p.stem}"
        for package in ("extract", "recording")
        for p in (REPO / "pipeline" / package).glob("*.py")
        if p.stem != "__init__"
    )
    code = (
        "import importlib, json, sys\n"
        f"for m in {modules + ['pipeline.cli.extract']!r}: importlib.import_module(m)\n"
        "from pipeline.config import load_params\n"
        "from pipeline.config.extract import settings_from_params\n"
        f"settings_from_params(load_params({str(params_file)!r}))\n"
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
    assert {"pipeline.extract.stage", "pipeline.cameras.camera"} <= loaded
    assert sorted(m for m in loaded if m == "pipeline.rig" or m.startswith("pipeline.rig.")) == []
