"""MuJoCo loaders for Baxter: the model, the scene, an editable MjSpec, the home keyframe."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import mujoco

from robots.baxter import MJCF_PATH, SCENE_PATH, load
from robots.mjcf import velocity_limits

__all__ = ["home_data", "model", "set_joints", "spec", "velocity_limits"]


def spec(scene: bool = True) -> mujoco.MjSpec:
    """An editable MjSpec of the scene (or the robot alone) to add parts and tools before compiling."""
    return mujoco.MjSpec.from_file(str(SCENE_PATH if scene else MJCF_PATH))


def model(scene: bool = True) -> mujoco.MjModel:
    """The compiled MuJoCo model of the scene (robot + workcell) or of the robot alone."""
    path: Path = SCENE_PATH if scene else MJCF_PATH
    return mujoco.MjModel.from_xml_path(str(path))


def set_joints(
    m: mujoco.MjModel, d: mujoco.MjData, q: Mapping[str, float], *, ctrl: bool = True
) -> None:
    """Write joint angles (rad) into ``d.qpos`` and, with ``ctrl``, the matching position actuators' ``d.ctrl``."""
    for name, value in q.items():
        d.qpos[m.joint(name).qposadr[0]] = value
        if ctrl:
            aid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
            if aid >= 0:
                d.ctrl[aid] = value


def home_data(m: mujoco.MjModel) -> mujoco.MjData:
    """MjData at Baxter's home pose, actuators commanding it, grippers open, forward kinematics done."""
    d = mujoco.MjData(m)
    set_joints(m, d, load().home())
    for side in ("left", "right"):
        d.ctrl[m.actuator(f"{side}_gripper").id] = 0.02
        for finger in ("l", "r"):
            d.qpos[m.joint(f"{side}_{finger}_finger_joint").qposadr[0]] = 0.02
    mujoco.mj_forward(m, d)
    return d
