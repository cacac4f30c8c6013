"""Carrying a part to its goal S'i on the reference (inserting, aligning): pick it overhead, follow
the primitive anchored at the goal, find the hole by feel where the goal is in one, correct the
lateral error seen by the camera, let go.
"""

from __future__ import annotations

import logging

import numpy as np

from domains.se3 import FloatArray, inv_T, rotation_angle, trans, yaw_about
from executor.grounding import GroundedStep
from executor.report import Cause
from executor.sim.contacts import part_extent
from executor.skill_poses import T_PART_TCP, grasp_options, symmetric_goals
from executor.skills.cell import Cell, StepFailed, upright

LOG = logging.getLogger("pad.executor")

#: Before releasing a carried part the robot corrects lateral errors larger than this (m), seen
#: by looking at the part against its reference (a visual servoing step).
CORRECT_TOL = 0.0008
#: A carried part seen farther than this (m) from where it was seen in the hand as it was
#: grasped did not come along (it slipped out).
IN_HAND = 0.02
#: A carried part whose goal leaves its tip above the hole is pressed this far (m) into it to
#: feel whether it is over the hole (the gripper goes down) or on the board (it stalls).
PROBE_BELOW = 0.004
#: ... and is taken to be over the hole when the gripper gets this close (m) to the pressed depth.
PROBE_BLOCKED = 0.0005


def pick(cell: Cell, arm: str, part: str, st: GroundedStep | None = None) -> None:
    """Overhead grasp of a part where it is observed (paper's assumption)."""
    T_obs = cell.tracker.observe(part)
    G = _best_grasp(cell, arm, part, T_obs, st)
    T_grasp = T_obs @ G
    cell.move(arm, trans(0, 0, 0.08) @ T_grasp, 1.5)
    cell.move(arm, T_grasp, 0.8)
    cell.hold(arm, 0.1)
    cell.world.grasp(arm, part)
    cell.grasp_of[part] = inv_T(G)
    # where the part sits in the hand: as observed before the approach, from where the gripper stopped
    cell.held_at[part] = inv_T(cell.drivers[arm].gripper_pose()) @ T_obs
    LOG.debug(
        "grasped %s at t=%.2f: grasp centre off by %s mm",
        part,
        cell.world.data.time,
        np.round(
            (inv_T(cell.world.pose(part) @ G) @ cell.drivers[arm].gripper_pose())[:3, 3] * 1000, 1
        ),
    )
    cell.lift(arm, 0.10, 0.8)


def _best_grasp(
    cell: Cell, arm: str, part: str, T_obs: FloatArray, st: GroundedStep | None = None
) -> FloatArray:
    """The grasp (executor.skill_poses) needing the least wrist turn from the current gripper, among
    those with which the arm can also bring the part to the step's goal (executor.reach), if any."""
    here = cell.drivers[arm].gripper_pose()
    ranked = sorted(
        grasp_options(cell.catalogue.get(part)),
        key=lambda G: abs(yaw_about(inv_T(here) @ (T_obs @ G))),
    )
    if st is not None and cell.world.robot is not None:
        for G in ranked:
            if cell.can_carry(st, T_obs, G):
                return G
    return ranked[0]


def carry(cell: Cell, st: GroundedStep) -> None:
    """inserting / aligning: pick the part, bring it to S'i on the reference, search, release."""
    assert st.part is not None and st.frame is not None and st.goal is not None
    arm, part = st.arm, st.part
    if cell.world.grasped.get(arm) != part:
        if arm in cell.world.grasped:
            cell.world.release(arm)
        pick(cell, arm, part, st)
    # the part in hand: where the marker says, but upright in the gripper (an overhead grasp
    # of a part standing upright: only its position and yaw in the hand are uncertain)
    T_seen = inv_T(cell.drivers[arm].gripper_pose()) @ cell.tracker.observe(part)
    held = cell.held_at.get(part, cell.grasp_of[part])
    off = float(np.linalg.norm(T_seen[:3, 3] - held[:3, 3]))
    if off > IN_HAND:  # it did not come along: it slipped out
        cell.world.release(arm)  # the fingers close on nothing: open them
        raise StepFailed(Cause.DROPPED, f"{part} is not in the {arm} gripper (seen {off * 1e3:.0f} mm from where it was grasped)")
    T_grip_part = upright(T_seen, cell.grasp_of[part])
    T_tcp_gripper = inv_T(T_grip_part @ T_PART_TCP)
    # a symmetric part may end in any of its symmetric poses: take the one nearest the wrist
    T_ref = cell.observe_on_table(st.frame)
    here = cell.drivers[arm].gripper_pose()
    goals = symmetric_goals(cell.catalogue.get(part), st.goal)
    reachable = [S for S in goals if cell.can_follow(arm, st.action, T_ref @ S, T_tcp_gripper)]
    goal = min(
        reachable or goals,
        key=lambda S: rotation_angle(here[:3, :3].T @ (T_ref @ S @ inv_T(T_grip_part))[:3, :3]),
    )
    anchor = T_ref @ goal
    if LOG.isEnabledFor(logging.DEBUG):
        true_gp = inv_T(cell.drivers[arm].gripper_pose()) @ cell.world.pose(part)
        LOG.debug(
            "in-hand error %s mm; %s frame error %s mm",
            np.round((true_gp[:3, 3] - T_grip_part[:3, 3]) * 1e3, 2),
            st.frame,
            np.round(((inv_T(cell.world.pose(st.frame)) @ T_ref)[:3, 3]) * 1e3, 2),
        )
    T_end = cell.follow_primitive(arm, st.action, anchor, T_tcp_gripper)
    LOG.debug(
        "carry end: gripper %s, commanded %s",
        cell.drivers[arm].gripper_pose()[:3, 3],
        T_end[:3, 3],
    )
    probe = probe_depth(cell, st, goal) if st.action == "inserting" else 0.0
    if probe > 0.0:
        _press_into_hole(cell, st, T_end, T_ref, goal, probe)
    else:
        if st.action == "inserting":
            _search(cell, arm, T_end)
        _correct(cell, st, arm, T_ref, goal)
    cell.hold(arm, 0.15)
    cell.world.release(arm)
    cell.physics.try_seat(part)
    cell.hold(arm, 0.1)
    cell.lift(arm, 0.08)


def _press_into_hole(
    cell: Cell, st: GroundedStep, T_end: FloatArray, T_ref: FloatArray, goal: FloatArray, probe: float
) -> None:
    """The goal leaves the tip above the hole (a screw through a nut): press it ``probe`` m on into
    the hole, searching where the board stops it, then back up to S'i. The contact found the hole
    better than the marker can, so no visual correction follows."""
    arm = st.arm
    T_probe = trans(0, 0, -probe) @ T_end
    lag = cell.drivers[arm].gripper_pose()[:3, 3] - T_end[:3, 3]  # the servo's, in free air
    cell.move(arm, T_probe, 0.5)
    # in the hole the gripper sags below its command; on the board it stalls above it
    found = _search(cell, arm, T_probe, blocked=PROBE_BLOCKED)
    LOG.debug("probe %.1f mm: %s", probe * 1e3, found is not None)
    if found is not None:
        cell.move(arm, trans(0, 0, probe) @ _centre(cell, arm, found, lag), 0.5)
    else:
        cell.move(arm, T_end, 0.5)
        _correct(cell, st, arm, T_ref, goal)


def _correct(
    cell: Cell, st: GroundedStep, arm: str, T_ref: FloatArray, goal: FloatArray, rounds: int = 2
) -> None:
    """Before letting go: look at the part in hand against the reference, shift by the lateral error."""
    assert st.part is not None
    for _ in range(rounds):
        S_obs = inv_T(T_ref) @ cell.tracker.observe(st.part)
        d_ref = np.array([goal[0, 3] - S_obs[0, 3], goal[1, 3] - S_obs[1, 3], 0.0])
        if np.linalg.norm(d_ref) <= CORRECT_TOL:
            return
        d = T_ref[:3, :3] @ d_ref
        cell.move(arm, trans(*d) @ cell.drivers[arm].gripper_pose(), 0.4)
        cell.hold(arm, 0.1)


def probe_depth(cell: Cell, st: GroundedStep, goal: FloatArray) -> float:
    """How far (m) to press the part below S'i so its tip enters the hole it stands over (0: it does at S'i)."""
    assert st.part is not None and st.frame is not None
    lo, _, _ = part_extent(cell.world, st.part)
    for s in cell.world.sockets:
        if s.owner != st.frame:
            continue
        T = inv_T(s.T_owner_mouth) @ goal
        if np.hypot(T[0, 3], T[1, 3]) > s.radius:
            continue
        bottom = float(T[2, 3] + lo * T[2, 2])
        return bottom + PROBE_BELOW if bottom > -PROBE_BELOW else 0.0
    return 0.0


def _centre(cell: Cell, arm: str, T: FloatArray, lag: FloatArray, reach: float = 0.002) -> FloatArray:
    """With the tip in a hole at commanded pose T: feel its walls along x and y, return T moved to mid-way.

    Proprioception: where the gripper stops when pushed ``reach`` (m) sideways each way; ``lag``
    (3,) is the gripper's offset from its command in free air (m).
    """
    drv = cell.drivers[arm]
    shift = np.zeros(3)
    for axis in (0, 1):
        stops = []
        for sign in (1.0, -1.0):
            d = np.zeros(3)
            d[axis] = sign * reach
            cell.move(arm, trans(*d) @ T, 0.3)
            cell.hold(arm, 0.1)
            stops.append(drv.gripper_pose()[axis, 3])
        cell.move(arm, T, 0.2)
        shift[axis] = 0.5 * (stops[0] + stops[1]) - T[axis, 3] - lag[axis]
    LOG.debug("centred in the hole by %s mm", np.round(shift * 1e3, 2))
    return trans(*shift) @ T


def _search(
    cell: Cell, arm: str, T_end: FloatArray, blocked: float = 0.002, points: int = 30
) -> FloatArray | None:
    """Spiral search when the part stops above its goal depth (proprioception: the gripper height).

    Returns the commanded gripper pose where the part went down (None: not found).
    """
    drv = cell.drivers[arm]
    if drv.gripper_pose()[2, 3] - T_end[2, 3] <= blocked:
        return T_end
    golden = np.pi * (3.0 - np.sqrt(5.0))
    for k in range(1, points + 1):
        r = 0.0007 * np.sqrt(k)
        off = trans(r * np.cos(k * golden), r * np.sin(k * golden), 0.0)
        T = off @ T_end
        cell.move(arm, trans(0, 0, 0.004) @ T, 0.25)
        cell.move(arm, trans(0, 0, -0.002) @ T, 0.3)
        if drv.gripper_pose()[2, 3] - T_end[2, 3] <= blocked:
            return T
    return None
