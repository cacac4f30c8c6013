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


@pytest.fixture(scope="session")
def small_demo(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A small simulated demonstration folder: baseboard, bolt, hammer; inserting then hammering
    (2 views per part and state at 320x240). Read-only: tests write elsewhere."""
    import json

    from perception.sim.camera import RGBDCamera
    from perception.sim.demonstration import DemoOptions, scenario_script, write_demonstration

    d = tmp_path_factory.mktemp("small-demo")
    data = scenario_script("paper").to_json()
    data["steps"] = data["steps"][:2]
    data["objects"] = {"baseboard": "part", "bolt": "part", "hammer": "tool"}
    (d / "mini.json").write_text(json.dumps(data))
    write_demonstration(d / "demo", scenario=d / "mini.json", subject=1, seed=3,
                        options=DemoOptions(part_views=2, state_views=2, camera=RGBDCamera().scaled(320, 240)))
    return d / "demo"
