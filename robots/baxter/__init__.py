"""The Rethink Baxter: MJCF model, scene, MuJoCo and Pinocchio loaders.

Frames: the MuJoCo world frame is Baxter's ``base`` frame (URDF link ``base``: x forward, y left,
z up, at the top of the pedestal). Every pose given to or returned by the robot API is in it.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import numpy as np

from robots import Arm

HERE = Path(__file__).resolve().parent
MJCF_PATH = HERE / "baxter.xml"
SCENE_PATH = HERE / "scene.xml"

JOINT_SUFFIXES = ("s0", "s1", "e0", "e1", "w0", "w1", "w2")

# Rethink's "untucked" pose (baxter_tools tuck_arms.py): grippers down, about 0.25 m above the base
# frame in front of the robot; the right arm mirrors the left (s0, e0, w0, w2 change sign).
_LEFT_HOME = (-0.08, -1.0, -1.19, 1.94, 0.67, 1.03, -0.5)
_RIGHT_HOME = (0.08, -1.0, 1.19, 1.94, -0.67, 1.03, 0.5)

# Surfaces of the scene (scene.xml), base frame, metres.
TABLE_TOP_Z = -0.15
T_BASE_WORKSTATION = np.array(
    [
        [1.0, 0.0, 0.0, 0.65],
        [0.0, 1.0, 0.0, 0.0],
        [0.0, 0.0, 1.0, TABLE_TOP_Z],
        [0.0, 0.0, 0.0, 1.0],
    ]
)
T_BASE_TURNTABLE = np.array(
    [
        [1.0, 0.0, 0.0, 0.60],
        [0.0, 1.0, 0.0, 0.45],
        [0.0, 0.0, 1.0, TABLE_TOP_Z + 0.02],
        [0.0, 0.0, 0.0, 1.0],
    ]
)
# Tool mount (body/site "<arm>_tool_mount", between the finger pads) in the gripper-site frame.
T_GRIPPER_TOOLMOUNT = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.035], [0.0, 0.0, 0.0, 1.0]]
)
GRIPPER_OPEN = 0.02  # m per finger (actuator "<arm>_gripper" ctrl)
for _T in (T_BASE_WORKSTATION, T_BASE_TURNTABLE, T_GRIPPER_TOOLMOUNT):
    _T.setflags(write=False)  # shared constants: read-only


def _arm(side: str, home: tuple[float, ...]) -> Arm:
    return Arm(
        name=side,
        joints=tuple(f"{side}_{s}" for s in JOINT_SUFFIXES),
        site=f"{side}_gripper",
        home=home,
    )


@dataclass(frozen=True)
class Baxter:
    """Baxter as a ``robots.Robot``, plus the workcell constants of its scene."""

    name: str = "baxter"
    mjcf_path: Path = MJCF_PATH
    scene_path: Path = SCENE_PATH
    arms: Mapping[str, Arm] = field(
        default_factory=lambda: MappingProxyType(
            {"left": _arm("left", _LEFT_HOME), "right": _arm("right", _RIGHT_HOME)}
        )
    )

    def __post_init__(self) -> None:
        # read-only view, whatever mapping was passed (frozen: assign through object)
        object.__setattr__(self, "arms", MappingProxyType(dict(self.arms)))

    def __reduce__(self) -> tuple[type[Baxter], tuple[str, Path, Path, dict[str, Arm]]]:
        """Pickle support (mappingproxy is not picklable): for parallel trials."""
        return (Baxter, (self.name, self.mjcf_path, self.scene_path, dict(self.arms)))

    def __hash__(self) -> int:
        return hash((self.name, self.mjcf_path, self.scene_path, tuple(self.arms.items())))

    def home(self) -> Mapping[str, float]:
        """Joint name -> angle (rad) of the home pose (both arms untucked, head centred)."""
        q: dict[str, float] = {}
        for arm in self.arms.values():
            q.update(zip(arm.joints, arm.home, strict=True))
        q["head_pan"] = 0.0
        return q

    def arm_of_site(self, site: str) -> Arm:
        """The arm whose end-effector site is ``site``; raises KeyError listing the valid sites."""
        for arm in self.arms.values():
            if arm.site == site:
                return arm
        known = ", ".join(a.site for a in self.arms.values())
        raise KeyError(f"unknown site {site!r}; known: {known}")


def load() -> Baxter:
    """The Baxter robot description (paths to the MJCF model and scene, arms, home pose)."""
    return Baxter()
