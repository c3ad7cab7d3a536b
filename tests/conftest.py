"""Shared pytest fixtures. Named fixture problems live in tests/problems.py."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
SHARED = REPO.parent / "shared"
FINGER_DATA = SHARED / "data" / "learning-cube-finger"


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
    """The shared real finger measurements (alpha.csv, shapes.csv)."""
    if not (FINGER_DATA / "alpha.csv").is_file():
        pytest.fail(
            f"shared finger data not found at {FINGER_DATA}; the checkout must sit beside shared/"
        )
    return FINGER_DATA
