"""Pinocchio models of a robot, built from its MJCF (the same description MuJoCo simulates).

Pinocchio turns bodies, sites and fixed joints into frames. Rethink's URDF names a fixed joint
like its child link (``left_hand``), which gives two frames of one name and makes
``pin.buildReducedModel`` fail ("Several frames match the filter"); ``unique_frame_names``
renames the duplicates (models exported from MJCF have none, reference URDFs do).
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import mujoco
import pinocchio as pin

from robots import Robot
from robots.mjcf import urdf_from_mujoco


def unique_frame_names(model: pin.Model) -> pin.Model:
    """Rename repeated frame names in place: the body/site frame keeps the name, the others get ``_<type>``."""
    counts = Counter(f.name for f in model.frames)
    for i, frame in enumerate(model.frames):
        if counts[frame.name] > 1 and frame.type not in (
            pin.FrameType.BODY,
            pin.FrameType.OP_FRAME,
        ):
            renamed = model.frames[i]
            renamed.name = f"{frame.name}_{str(frame.type).rsplit('.', 1)[-1].lower()}"
            model.frames[i] = renamed
    return model


def from_urdf(path: Path) -> pin.Model:
    """A Pinocchio model of a URDF file with unique frame names (for comparisons against reference files)."""
    return unique_frame_names(pin.buildModelFromUrdf(str(path)))


def from_mjcf(path: Path) -> pin.Model:
    """The full Pinocchio model of an MJCF robot file, with its joint, velocity and effort limits."""
    return unique_frame_names(
        pin.buildModelFromXML(urdf_from_mujoco(mujoco.MjModel.from_xml_path(str(path))))
    )


def arm_model(robot: Robot, arm: str) -> pin.Model:
    """The model of one arm of ``robot`` (its joints in chain order), every other joint locked at home."""
    if arm not in robot.arms:
        raise KeyError(f"unknown arm {arm!r}; known: {', '.join(robot.arms)}")
    full = from_mjcf(robot.mjcf_path)
    joints = robot.arms[arm].joints
    home = robot.home()
    q_ref = pin.neutral(full)
    for jid in range(1, full.njoints):
        name = full.names[jid]
        if name in home:
            q_ref[full.joints[jid].idx_q] = home[name]
    lock = [jid for jid in range(1, full.njoints) if full.names[jid] not in set(joints)]
    reduced = pin.buildReducedModel(full, lock, q_ref)
    if tuple(reduced.names[1:]) != tuple(joints):
        raise ValueError(
            f"arm {arm!r}: model joint order {tuple(reduced.names[1:])} differs from {tuple(joints)}"
        )
    return reduced
