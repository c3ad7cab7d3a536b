"""The runtime stays numpy-only."""

from __future__ import annotations

import json
import subprocess
import sys

HEAVY = (
    "scipy",
    "osqp",
    "cv2",
    "typer",
    "click",
    "pyarrow",
    "sklearn",
    "matplotlib",
    "pandas",
    "rich",
    "mcap",
)


def test_importing_runtime_loads_no_heavy_module(repo_root):
    """`import pipeline.runtime` (and loading its solvers) pulls in numpy and nothing heavy."""
    code = (
        "import sys, json, pipeline.runtime, pipeline.runtime.regions; "
        "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules})))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=repo_root, capture_output=True, text=True, check=True
    )
    loaded = set(json.loads(out.stdout))
    assert "numpy" in loaded
    assert not loaded & set(HEAVY), f"heavy modules loaded: {sorted(loaded & set(HEAVY))}"
