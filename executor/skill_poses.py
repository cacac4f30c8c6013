"""Where the skills put the grasp centre: grasps, tool mounts and anchor options, as pure functions.

The skills (executor.skills) choose among these options when they act; executor.reach checks
the same options before anything moves, so a reach fact and the motion it stands for agree.
Poses are 4x4; ``T_part`` is a part's model frame (base frame), ``S`` a state in the
reference's model frame.
"""

from __future__ import annotations

import math

import numpy as np

from domains.catalogue import ObjectSpec
from domains.se3 import FloatArray, inv_T, rot_x_T, rot_z_T, trans, wrap, yaw_about
from executor.sim.contacts import part_extent_of
from executor.sim.objects import approach_tcp

#: Carried parts: the primitive's TCP is the part's frame turned to point down (perception.sim.teacher).
T_PART_TCP = rot_x_T(np.pi)
#: Tools mounted along the wrist axis (their TCP straight ahead of the gripper): a screwdriver
#: turns with the last wrist joint, as in the paper's Fig. 27. Others use their catalogue grasp.
AXIAL_MOUNT = ("screwdriver",)
#: Tools are fixed this far (m) beyond the grasp centre: at the finger tips.
TOOL_GRIP_DEPTH = 0.03
#: How far (m) the finger pads reach beyond the grasp centre along the approach (robots/baxter),
#: and the gap kept between their tips and the surface a part stands on.
FINGER_REACH = 0.035
TIP_CLEARANCE = 0.003
#: Yaws (rad) of an overhead grasp of a part with continuous symmetry about its axis.
CONTINUOUS_YAWS = tuple(k * math.pi / 4 for k in range(8))
#: Sides a hammer may strike from (rad about the part's axis): the demonstrations' loose yaw.
HAMMER_SIDES = tuple(k * math.pi / 4 for k in range(8))


def grasp_options(spec: ObjectSpec) -> list[FloatArray]:
    """Overhead grasps of a part (T_part_grasp): the catalogue's under the part's symmetry, and flipped."""
    G0 = fingertip_grasp(spec, np.asarray(spec.grasps[0], dtype=float) if spec.grasps else rot_x_T(np.pi))
    if spec.symmetry.order == 0:
        turns = [rot_z_T(a) for a in CONTINUOUS_YAWS]
    else:
        turns = [np.asarray(R, dtype=float) for R in spec.symmetry.rotations()]
    out: list[FloatArray] = []
    for G in [R @ G0 for R in turns] + [R @ rot_z_T(np.pi) @ G0 for R in turns]:
        if not any(np.allclose(G, H, atol=1e-9) for H in out):
            out.append(G)
    return out


def fingertip_grasp(spec: ObjectSpec, G: FloatArray) -> FloatArray:
    """``G`` backed off along its approach until the finger tips stay ``TIP_CLEARANCE`` above the
    part's bottom: a grasp lower than that (a nut 12 mm tall) would drive the fingers into the
    table the part stands on, and the hand would stop short and off-centre."""
    lo, _, _ = part_extent_of(spec)
    tip = G[:3, 3] + FINGER_REACH * G[:3, 2]  # in the part's model frame, z up
    short = lo + TIP_CLEARANCE - float(tip[2])
    if short <= 0.0 or G[2, 2] >= 0.0:  # already clear, or not approaching from above
        return G
    return trans(0.0, 0.0, short) @ G


def symmetric_goals(spec: ObjectSpec, goal: FloatArray) -> list[FloatArray]:
    """The goal S' and its copies under the part's symmetry (all the same assembled state)."""
    if spec.symmetry.order == 0:
        return [goal @ rot_z_T(a) for a in CONTINUOUS_YAWS]
    return [goal @ np.asarray(R, dtype=float) for R in spec.symmetry.rotations()]


def carried_tcp(T_grasp_part: FloatArray) -> FloatArray:
    """T_tcp_grasp of a part held with grasp-centre-to-part pose ``T_grasp_part``."""
    return inv_T(T_grasp_part @ T_PART_TCP)


def mount_pose(spec: ObjectSpec) -> FloatArray | None:
    """T_grasp_tool of a mounted tool: where the operator fixes it in the gripper (None: no grasp known)."""
    if not spec.grasps:
        return None
    G = np.asarray(spec.grasps[0], dtype=float)
    if spec.id not in AXIAL_MOUNT or spec.tip_T is None:
        # held at the finger tips, so the long fingers stay clear of what the tool works on
        return trans(0, 0, TOOL_GRIP_DEPTH) @ inv_T(G)
    tcp = approach_tcp(spec)
    reach = float(np.linalg.norm(tcp[:3, 3] - G[:3, 3]))
    return trans(0, 0, reach) @ inv_T(tcp)


def mounted_tcp(spec: ObjectSpec) -> FloatArray:
    """T_tcp_grasp of a tool mounted at ``mount_pose``: from its working frame to the grasp centre."""
    mount = mount_pose(spec)
    return inv_T((np.eye(4) if mount is None else mount) @ approach_tcp(spec))


def hammer_anchors(T_part: FloatArray) -> list[FloatArray]:
    """The hammering primitive's anchors: the part where it is, turned to each side a strike may come from."""
    return [T_part @ rot_z_T(a) for a in HAMMER_SIDES]


def wrench_anchor(T_part: FloatArray, S: FloatArray, goal: FloatArray) -> FloatArray:
    """The wrenching primitive's anchor: the part where it is, turned by what remains to the goal."""
    return T_part @ rot_z_T(yaw_about(inv_T(S) @ goal))


def screw_anchors(T_part: FloatArray, S: FloatArray, goal: FloatArray, pitch: float) -> list[FloatArray]:
    """Where the screwdriver's half turn may start: on either copy of the slot.

    The teacher's half turn starts 90 deg before the goal frame and half a pitch above it; the
    slot repeats every 180 deg. The turn left to the goal: whole half turns from the depth, the
    fine angle from the slot's yaw; the last attempt turns only what remains (the blade comes
    down off the slot and engages part-way through the primitive's half turn).
    """
    left = float(np.clip(screw_turn_left(S, goal, pitch), 0.0, np.pi))
    advance = pitch / 2.0 * left / np.pi
    return [T_part @ trans(0, 0, -advance) @ rot_z_T(left - np.pi / 2 + k * np.pi) for k in (0, 1)]


def screw_turn_left(S: FloatArray, goal: FloatArray, pitch: float) -> float:
    """The turn (rad, about the screw's axis, either way) left from state S to the goal: whole half
    turns from the depth (``pitch`` m per turn), the fine angle from the slot's yaw modulo its
    half-turn symmetry."""
    coarse = 2 * np.pi * (S[2, 3] - goal[2, 3]) / pitch if pitch > 0 else np.pi
    fine = wrap(yaw_about(inv_T(S) @ goal), np.pi)
    return float(round((coarse - fine) / np.pi) * np.pi + fine)
