"""Robots PAD can drive. Each robot is a folder ``robots/<name>/`` whose ``load()`` returns a Robot.

This package imports nothing else from PAD.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol, runtime_checkable


@dataclass(frozen=True)
class Arm:
    """One arm: its joint names in chain order, its end-effector site, its home configuration (rad)."""

    name: str
    joints: tuple[str, ...]
    site: str
    home: tuple[float, ...]


@runtime_checkable
class Robot(Protocol):
    """What the executor needs of a robot."""

    # read-only properties so that frozen dataclasses satisfy the protocol
    @property
    def name(self) -> str: ...
    @property
    def mjcf_path(self) -> Path:  # the robot alone (MJCF)
        ...
    @property
    def scene_path(self) -> Path:  # robot + workcell, includes mjcf_path
        ...
    @property
    def arms(self) -> Mapping[str, Arm]:  # arm name ("left", "right") → Arm
        ...

    def home(self) -> Mapping[str, float]:
        """Joint name → angle (rad) of the home pose."""
        ...


def load(name: str) -> Robot:
    """Load the robot of folder ``robots/<name>/`` by calling its ``load()``."""
    try:
        module = importlib.import_module(f"robots.{name}")
    except ModuleNotFoundError as err:
        known = sorted(
            p.name for p in Path(__file__).parent.iterdir() if (p / "__init__.py").exists()
        )
        raise ValueError(f"unknown robot {name!r}; known: {', '.join(known)}") from err
    robot: Robot = module.load()
    return robot
