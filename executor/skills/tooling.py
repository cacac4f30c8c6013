"""Skills with a mounted tool: hammering (strikes on the bolt head where it is now), wrenching and
screwing (engage the head where it is, turn what remains to the goal, let go).
"""

from __future__ import annotations

import numpy as np

from domains.se3 import FloatArray, inv_T, rot_z_T, trans, wrap, yaw_about
from executor.grounding import GroundedStep
from executor.skills.cell import Cell


def hammer(cell: Cell, st: GroundedStep) -> None:
    """hammering: strikes on the bolt's head where it is observed now."""
    assert st.part is not None
    tool = cell.need_tool(st)
    T_part = cell.tracker.observe(st.part)
    # the hammer may come from any side of the bolt (the demos' loose yaw): take the side
    # where the arm has most room
    T_tcp_gripper = cell.tool_tcp_gripper(st.arm, tool)
    options = [T_part @ rot_z_T(k * np.pi / 4) for k in range(8)]
    anchor = cell.roomiest(st.arm, st.action, options, T_tcp_gripper)
    cell.follow_primitive(st.arm, st.action, anchor, T_tcp_gripper)
    cell.lift(st.arm, 0.05)


def turn(cell: Cell, st: GroundedStep) -> None:
    """wrenching / screwing: engage the head where it is, turn, let go."""
    assert st.part is not None and st.goal is not None and st.frame is not None
    tool = cell.need_tool(st)
    cell.physics.targets[tool] = st.part
    T_part = cell.tracker.observe(st.part)
    if st.action == "wrenching":
        S_obs = inv_T(cell.tracker.observe(st.frame)) @ T_part
        remaining = yaw_about(inv_T(S_obs) @ st.goal)
        anchor = T_part @ rot_z_T(remaining)
    else:
        anchor = _screw_anchor(cell, st, tool, T_part)
    cell.follow_primitive(st.arm, st.action, anchor, cell.tool_tcp_gripper(st.arm, tool))
    cell.hold(st.arm, 0.1)
    cell.physics.disengage(tool)
    cell.physics.suspended.add(tool)
    try:
        cell.lift(st.arm, 0.05)
    finally:
        cell.physics.suspended.discard(tool)


def _screw_anchor(cell: Cell, st: GroundedStep, tool: str, T_part: FloatArray) -> FloatArray:
    """Where the screwdriver's half turn starts.

    The teacher's half turn starts 90 deg before the goal frame and half a pitch above it; the
    slot repeats every 180 deg: start on whichever copy keeps the wrist in range. The turn left
    to the goal: whole half turns from the depth, the fine angle from the slot's observed yaw;
    the last attempt turns only what remains (the blade comes down off the slot and engages
    part-way through the primitive's half turn).
    """
    assert st.part is not None and st.goal is not None and st.frame is not None
    pitch = float(cell.catalogue.get(st.part).thread_pitch or 0.0)
    S_obs = inv_T(cell.observe_on_table(st.frame)) @ T_part
    coarse = 2 * np.pi * (S_obs[2, 3] - st.goal[2, 3]) / pitch if pitch > 0 else np.pi
    fine = wrap(yaw_about(inv_T(S_obs) @ st.goal), np.pi)
    left = float(np.clip(round((coarse - fine) / np.pi) * np.pi + fine, 0.0, np.pi))
    advance = pitch / 2.0 * left / np.pi
    options = [
        T_part @ trans(0, 0, -advance) @ rot_z_T(left - np.pi / 2 + k * np.pi) for k in (0, 1)
    ]
    return cell.roomiest(st.arm, st.action, options, cell.tool_tcp_gripper(st.arm, tool))
