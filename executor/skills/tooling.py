"""Skills with a mounted tool: hammering (strikes on the bolt head where it is now), wrenching and
screwing (engage the head where it is, turn what remains to the goal, let go).

Fine alignment: a strike aims through the head by what remains of the way down (a position-
controlled hammer stopping on the head's top would only tap it); a turn within ``FINE_TURN`` of
the goal is made by engaging the tool aligned with the head as observed and turning exactly what
remains, either way (the learned primitive sweeps the tool onto the head and engages it a few
degrees early, where the head's angle tolerance lets it in).
"""

from __future__ import annotations

import numpy as np

from domains.se3 import FloatArray, inv_T, rot_z_T, trans, yaw_about
from executor.grounding import GroundedStep
from executor.motion import Unreachable
from executor.skill_poses import hammer_anchors, screw_anchors, screw_turn_left, wrench_anchor
from executor.skills.cell import Cell

#: A strike aims this far (m) below where the head must end, and at most this far below its top.
STRIKE_THROUGH = 0.001
STRIKE_MAX = 0.010
#: A remaining turn (rad) this small is made by the fine turn instead of the primitive.
FINE_TURN = np.deg2rad(10.0)
#: The fine turn lowers the engaged tool from this far (m) above its working height.
FINE_ABOVE = 0.008


def hammer(cell: Cell, st: GroundedStep) -> None:
    """hammering: strikes on the bolt's head where it is observed now, aimed through it."""
    assert st.part is not None and st.frame is not None and st.goal is not None
    tool = cell.need_tool(st)
    T_part = cell.tracker.observe(st.part)
    S_obs = inv_T(cell.observe_on_table(st.frame)) @ T_part
    aim = float(np.clip(S_obs[2, 3] - st.goal[2, 3] + STRIKE_THROUGH, 0.0, STRIKE_MAX))
    # the hammer may come from any side of the bolt (the demos' loose yaw): take the side
    # where the arm has most room
    T_tcp_gripper = cell.tool_tcp_gripper(st.arm, tool)
    options = hammer_anchors(T_part @ trans(0, 0, -aim))
    anchor = cell.roomiest(st.arm, st.action, options, T_tcp_gripper, cell.bystanders(st))
    cell.follow_primitive(st.arm, st.action, anchor, T_tcp_gripper)
    cell.lift(st.arm, 0.05)


def turn(cell: Cell, st: GroundedStep) -> None:
    """wrenching / screwing: engage the head where it is, turn, let go."""
    assert st.part is not None and st.goal is not None and st.frame is not None
    tool = cell.need_tool(st)
    cell.physics.targets[tool] = st.part
    T_part = cell.tracker.observe(st.part)
    S_obs = inv_T(cell.observe_on_table(st.frame)) @ T_part
    remaining = _remaining_turn(cell, st, S_obs)
    if abs(remaining) <= FINE_TURN:
        _fine_turn(cell, st, tool, T_part, remaining)
    else:
        if st.action == "wrenching":
            anchor = wrench_anchor(T_part, S_obs, st.goal)
        else:
            anchor = _screw_anchor(cell, st, tool, T_part, S_obs)
        cell.follow_primitive(st.arm, st.action, anchor, cell.tool_tcp_gripper(st.arm, tool))
    _let_go(cell, st.arm, tool)


def _remaining_turn(cell: Cell, st: GroundedStep, S_obs: FloatArray) -> float:
    """The turn (rad, about the part axis, either way) left to the goal, from the observed state."""
    assert st.part is not None and st.goal is not None
    if st.action == "screwing":
        pitch = float(cell.catalogue.get(st.part).thread_pitch or 0.0)
        return screw_turn_left(S_obs, st.goal, pitch)
    return yaw_about(inv_T(S_obs) @ st.goal)


def _screw_anchor(
    cell: Cell, st: GroundedStep, tool: str, T_part: FloatArray, S_obs: FloatArray
) -> FloatArray:
    """Where the screwdriver's half turn starts: the copy of the slot (executor.skill_poses) that
    keeps the wrist in range; an attempt turns at most a half turn, the last only what is left."""
    assert st.part is not None and st.goal is not None
    pitch = float(cell.catalogue.get(st.part).thread_pitch or 0.0)
    options = screw_anchors(T_part, S_obs, st.goal, pitch)
    return cell.roomiest(st.arm, st.action, options, cell.tool_tcp_gripper(st.arm, tool), cell.bystanders(st))


def _fine_turn(
    cell: Cell, st: GroundedStep, tool: str, T_part: FloatArray, remaining: float
) -> None:
    """Engage the tool aligned with the head as observed, turn it by ``remaining`` rad, either way.

    The working pose is the learned primitive's end (its height on the head), turned to the
    head's observed angle; a threaded part advances with the turn and the tool follows it.
    """
    assert st.part is not None
    spec = cell.catalogue.get(st.part)
    pitch = float(spec.thread_pitch or 0.0)
    order = max(int(spec.symmetry.order), 1)
    end = np.asarray(cell.primitives[st.action].generalize(np.eye(4)).poses[-1])
    E0 = rot_z_T(-yaw_about(end)) @ end  # the end pose, turned to the head's zero angle
    T_tcp_gripper = cell.tool_tcp_gripper(st.arm, tool)
    drv = cell.drivers[st.arm]
    phis = np.linspace(0.0, remaining, 6)
    last: Exception | None = None
    for k in range(order):  # the head's symmetric copies: the first the wrist can turn on
        base = T_part @ rot_z_T(2 * np.pi * k / order)
        poses = [
            base @ trans(0, 0, -pitch * p / (2 * np.pi)) @ rot_z_T(p) @ E0 @ T_tcp_gripper
            for p in phis
        ]
        above = (base @ trans(0, 0, FINE_ABOVE) @ E0) @ T_tcp_gripper
        try:
            qs = drv.solve_path(np.stack([above, *poses]))
        except Unreachable as err:
            last = err
            continue
        if any(drv.self_collides(q) for q in qs):
            continue
        cell.move(st.arm, above, 1.0)
        cell.move(st.arm, poses[0], 0.6)
        cell.hold(st.arm, 0.1)
        cell.do(drv.follow(np.linspace(0.2, 1.0, len(poses) - 1), np.stack(poses[1:])))
        return
    raise last or Unreachable("no copy of the head's angle lets the wrist make the fine turn")


def _let_go(cell: Cell, arm: str, tool: str) -> None:
    """Hold, disengage the tool and lift it clear without engaging anything on the way."""
    cell.hold(arm, 0.1)
    cell.physics.disengage(tool)
    cell.physics.suspended.add(tool)
    try:
        cell.lift(arm, 0.05)
    finally:
        cell.physics.suspended.discard(tool)
