"""Skills with a mounted tool: hammering (strikes on the bolt head where it is now), wrenching and
screwing (engage the head where it is, turn what remains to the goal, let go).
"""

from __future__ import annotations

from domains.se3 import FloatArray, inv_T
from executor.grounding import GroundedStep
from executor.skill_poses import hammer_anchors, screw_anchors, wrench_anchor
from executor.skills.cell import Cell


def hammer(cell: Cell, st: GroundedStep) -> None:
    """hammering: strikes on the bolt's head where it is observed now."""
    assert st.part is not None
    tool = cell.need_tool(st)
    T_part = cell.tracker.observe(st.part)
    # the hammer may come from any side of the bolt (the demos' loose yaw): take the side
    # where the arm has most room
    T_tcp_gripper = cell.tool_tcp_gripper(st.arm, tool)
    anchor = cell.roomiest(st.arm, st.action, hammer_anchors(T_part), T_tcp_gripper)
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
        anchor = wrench_anchor(T_part, S_obs, st.goal)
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
    """Where the screwdriver's half turn starts: the copy of the slot (executor.skill_poses) that
    keeps the wrist in range."""
    assert st.part is not None and st.goal is not None and st.frame is not None
    pitch = float(cell.catalogue.get(st.part).thread_pitch or 0.0)
    S_obs = inv_T(cell.observe_on_table(st.frame)) @ T_part
    options = screw_anchors(T_part, S_obs, st.goal, pitch)
    return cell.roomiest(st.arm, st.action, options, cell.tool_tcp_gripper(st.arm, tool))
