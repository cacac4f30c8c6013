"""Shared fixtures. Reference data (../shared/reference) is only reached through `reference_dir`."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

os.environ.setdefault("MUJOCO_GL", "egl")


def _reference_path() -> Path:
    env = os.environ.get("PAD_REFERENCE")
    return Path(env) if env else REPO.parent / "shared" / "reference"


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO


@pytest.fixture(scope="session")
def reference_dir() -> Path:
    """The shared reference data folder; the test is skipped when it is absent."""
    path = _reference_path()
    if not path.is_dir():
        pytest.skip(f"reference data not found at {path}")
    return path
