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


def test_importing_runtime_loads_numpy_and_nothing_else(repo_root):
    """`import pipeline.runtime` (bundle, solvers, model) loads numpy, the standard library and softik only."""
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
    others = sorted(
        m
        for m in loaded - set(sys.stdlib_module_names) - {"numpy", "pipeline"}
        if not m.startswith("_")
    )
    assert not others, f"third-party modules loaded besides numpy: {others}"
