"""Shared pytest fixtures. Named fixture problems live in tests/problems.py."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
FINGER_DATA = REPO / "data" / "external" / "learning-cube-finger"


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The checkout's root folder."""
    return REPO


@pytest.fixture(scope="session")
def params_file() -> Path:
    """The checkout's params.toml."""
    return REPO / "params.toml"


@pytest.fixture(scope="session")
def finger_data() -> Path:
    """The real finger measurements vendored in data/external/ (alpha.csv, shapes.csv)."""
    return FINGER_DATA
