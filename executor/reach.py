"""Which parts each arm can reach: IK on the poses the robot's skills take, in a given scene.

The robot's skills (executor.skills) move the grasp centre through poses that follow from the
scene and the skill script: an overhead grasp of a part where it stands and the approach above
it; the learned primitive generalised at the step's anchor (its start, middle and end), with the
part in hand or the tool mounted; an overhead pose above an assembled part. A step offers
*options* (the grasps of a symmetric part, the sides a hammer may strike from, the two slot
copies of a screw head); it is feasible for an arm when every pose of one option has an IK
solution within the executor's tolerances.

Facts for the planner (``reach_map``): an arm reaches
- a single part when every step that acts on it is feasible for the arm (picking it where it
  stands included) and, for a part no step moves (the baseboard), the pose above it;
- an assembled part cpK when the pose above the part of step K, assembled, is reachable.
So a plan step ``(action p r ... g)`` that the domain allows (reach of p and of r) is one the
arm can make. Poses of later steps are predicted from the script: a part is where the last
earlier step acting on it left it (its state S'), in its reference's frame where it stands.

The same needs check a grounded plan before anything moves (``check_steps``). IK here is
deterministic: a fixed iteration budget instead of a wall-clock one, so a problem built from
the same scene is the same problem on any machine and under any load.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from domains.catalogue import Catalogue, ObjectSpec
from domains.errors import ExecutionError
from domains.se3 import inv_T, trans
from domains.skills import SkillScript
from domains.vocabulary import TOOL_FOR_ACTION
from executor.grounding import GroundedStep, arm_of
from executor.reach_ik import (
    Miss,
    Need,
    ReachModel,
    model_for,
)
from executor.skill_poses import (
    carried_tcp,
    grasp_options,
    hammer_anchors,
    mounted_tcp,
    screw_anchors,
    symmetric_goals,
    wrench_anchor,
)
from learning.primitives import Primitive
from robots import Robot

FloatArray = np.ndarray

#: Actions whose skill carries the part to its goal (the others work on it with a tool).
CARRY_ACTIONS = ("inserting", "aligning")
#: Heights (m) of the approach above a grasp and of the pose above an assembled part.
APPROACH = 0.08
ABOVE = 0.05

def gripper_of(arm: str) -> str:
    """The PDDL gripper object of an arm: ``left`` -> ``left-gripper``."""
    return f"{arm}-gripper"


# ---- what a step needs -------------------------------------------------------------------


@dataclass(frozen=True)
class Op:
    """One skill step made concrete enough for geometry (poses 4x4, base frame unless said).

    goal: pose of ``part`` in ``frame``'s model frame after the step (S'); before: the part's
    pose before the step; T_frame: the reference frame object's pose.
    """

    index: int
    text: str
    action: str
    part: str
    tool: str | None
    goal: FloatArray
    before: FloatArray
    T_frame: FloatArray



def primitive_poses(prim: Primitive, anchor: FloatArray, T_tcp_grasp: FloatArray) -> tuple[FloatArray, ...]:
    """The primitive's start, middle and end, generalised at ``anchor``, as grasp-centre poses."""
    poses = np.asarray(prim.generalize(anchor).poses)
    n = len(poses)
    return tuple(poses[i] @ T_tcp_grasp for i in (0, n // 2, n - 1))


def op_needs(op: Op, catalogue: Catalogue, primitives: Mapping[str, Primitive]) -> Need:
    """What one step needs of the arm doing it (options: grasps and goal copies, or anchors)."""
    spec = catalogue.get(op.part)
    prim = primitives[op.action]
    what = f"step {op.index} {op.text}"
    if op.action in CARRY_ACTIONS:
        return carry_need(op, spec, prim, grasp_options(spec))
    tool = op.tool or TOOL_FOR_ACTION.get(op.action)
    if tool is None or tool not in catalogue:
        raise ExecutionError(f"{what}: no tool known for '{op.action}'")
    T_tcp_grasp = mounted_tcp(catalogue.get(tool))
    S = inv_T(op.T_frame) @ op.before  # the part's state before the step
    if op.action == "hammering":
        anchors = hammer_anchors(op.before)
    elif op.action == "screwing":
        anchors = screw_anchors(op.before, S, op.goal, float(spec.thread_pitch or 0.0))
    else:  # wrenching (and the other tool actions): turn what remains to the goal
        anchors = [wrench_anchor(op.before, S, op.goal)]
    return Need(what, op.part, tuple(primitive_poses(prim, A, T_tcp_grasp) for A in anchors))


def carry_need(op: Op, spec: ObjectSpec, prim: Primitive, grasps: Sequence[FloatArray]) -> Need:
    """Picking the part where it stands (approach, grasp) and following the primitive to one copy
    of its goal with the part in hand: one option per grasp and goal copy."""
    options = []
    for G in grasps:
        T_tcp_grasp = carried_tcp(inv_T(G))
        T_grasp = op.before @ G
        pick = (trans(0, 0, APPROACH) @ T_grasp, T_grasp)
        for S in symmetric_goals(spec, op.goal):
            options.append(pick + primitive_poses(prim, op.T_frame @ S, T_tcp_grasp))
    return Need(f"step {op.index} {op.text}", op.part, tuple(options), straight=True)


def above_need(subject: str, what: str, T_part: FloatArray, spec: ObjectSpec) -> Need:
    """An overhead pose above a part where it is (any of its grasps) and the approach to it."""
    options = tuple((trans(0, 0, ABOVE) @ T_part @ G, T_part @ G) for G in grasp_options(spec))
    return Need(what, subject, options, straight=True)


def script_ops(script: SkillScript, placements: Mapping[str, FloatArray]) -> list[tuple[Op, str]]:
    """Each script step as an Op with predicted poses, with the reference it names."""
    now = {k: np.asarray(v, dtype=float) for k, v in placements.items()}
    out = []
    for i, st in enumerate(script.steps, start=1):
        frame = script.base_of(st.reference)
        if st.part not in now or frame not in now:
            missing = st.part if st.part not in now else frame
            raise ExecutionError(f"step {i} of the script: the scene has no '{missing}'")
        goal = np.asarray(st.state.matrix, dtype=float)
        text = f"({st.action} {st.part} {st.reference})"
        out.append((Op(i, text, st.action, st.part, st.tool, goal, now[st.part], now[frame]), st.reference))
        now[st.part] = now[frame] @ goal
    return out


# ---- facts and checks ----------------------------------------------------------------------


@dataclass(frozen=True)
class ReachMap:
    """Per gripper the parts (single and assembled) it reaches, and per arm what it misses."""

    reach: Mapping[str, tuple[str, ...]]
    misses: tuple[Miss, ...]
    objects: tuple[str, ...]  # every part and composite judged


def object_needs(
    script: SkillScript,
    placements: Mapping[str, FloatArray],
    catalogue: Catalogue,
    primitives: Mapping[str, Primitive],
) -> dict[str, list[Need]]:
    """Per part and composite of the script, what an arm must be able to do to reach it."""
    ops = script_ops(script, placements)
    needs: dict[str, list[Need]] = {p: [] for p in script.parts()}
    for op, _ref in ops:
        needs.setdefault(op.part, []).append(op_needs(op, catalogue, primitives))
    for p, listed in needs.items():
        if not listed and p in placements:  # a part only worked on (the board): the pose above it
            listed.append(above_need(p, f"the pose above {p}", np.asarray(placements[p], dtype=float),
                                     catalogue.get(p)))
    for op, _ref in ops:
        st = script.steps[op.index - 1]
        T_after = op.T_frame @ op.goal
        needs[st.result] = [above_need(st.result, f"the pose above {st.result} ({op.part} assembled)",
                                       T_after, catalogue.get(op.part))]
    return needs


def reach_map(
    robot: Robot,
    catalogue: Catalogue,
    script: SkillScript,
    placements: Mapping[str, FloatArray],
    primitives: Mapping[str, Primitive],
    *,
    arms: Iterable[str] | None = None,
    model: ReachModel | None = None,
) -> ReachMap:
    """gripper -> the parts it reaches in the scene ``placements`` (base frame), for ``build_problem``."""
    model = model or model_for(robot)
    arms = list(arms) if arms is not None else list(robot.arms)
    for a in arms:
        if a not in robot.arms:
            raise ExecutionError(f"unknown arm '{a}'; known: {', '.join(robot.arms)}")
    needs = object_needs(script, placements, catalogue, primitives)
    reach: dict[str, tuple[str, ...]] = {}
    misses: list[Miss] = []
    for arm in arms:
        got = []
        for obj, listed in needs.items():
            missed = [m for m in (model.meets(arm, n) for n in listed) if m is not None]
            if missed:
                misses.append(missed[0])
            else:
                got.append(obj)
        reach[gripper_of(arm)] = tuple(got)
    return ReachMap(reach, tuple(misses), tuple(needs))


def check_ops(
    ops: Sequence[tuple[Op, str]],
    catalogue: Catalogue,
    primitives: Mapping[str, Primitive],
    model: ReachModel,
) -> Miss | None:
    """The first step (with its arm) whose needs the arm cannot meet; None when all can."""
    for op, arm in ops:
        if op.action not in primitives:
            continue
        miss = model.meets(arm, op_needs(op, catalogue, primitives))
        if miss is not None:
            return miss
    return None


def plan_ops(steps: Sequence[GroundedStep], placements: Mapping[str, FloatArray]) -> list[tuple[Op, str]]:
    """The skill steps of a grounded plan as Ops with predicted poses, each with its arm."""
    now = {k: np.asarray(v, dtype=float) for k, v in placements.items()}
    out = []
    for st in steps:
        if st.part is None or st.frame is None or st.goal is None:
            continue
        if st.part not in now or st.frame not in now:
            missing = st.part if st.part not in now else st.frame
            raise ExecutionError(f"step {st.index} {st.text}: the scene has no '{missing}'")
        goal = np.asarray(st.goal, dtype=float)
        out.append((Op(st.index, st.text, st.action, st.part, st.tool, goal, now[st.part], now[st.frame]), st.arm))
        now[st.part] = now[st.frame] @ goal
    return out


def check_steps(
    steps: Sequence[GroundedStep],
    placements: Mapping[str, FloatArray],
    catalogue: Catalogue,
    primitives: Mapping[str, Primitive],
    model: ReachModel,
) -> None:
    """Before anything moves: ExecutionError (bad input) naming the first step its arm cannot make."""
    miss = check_ops(plan_ops(steps, placements), catalogue, primitives, model)
    if miss is not None:
        raise ExecutionError(miss.message())


def scene_objects(script: SkillScript, catalogue: Catalogue) -> list[str]:
    """The objects a scene of the script holds: its objects, then the default tools of its steps."""
    objects = list(script.objects)
    for st in script.steps:
        tool = st.tool or TOOL_FOR_ACTION.get(st.action)
        if tool is not None:
            objects.append(tool)
    return [o for o in dict.fromkeys(objects) if o in catalogue]


@dataclass(frozen=True)
class Contradiction:
    """A stated ``(gripper-can-reach g p)`` the geometry does not bear out, and why."""

    gripper: str
    part: str
    why: str


def contradictions(
    stated: Iterable[tuple[str, str]], reach: ReachMap, robot: Robot
) -> list[Contradiction]:
    """The stated (gripper, part) reach facts the robot cannot honour in the scene of ``reach``."""
    misses = {(gripper_of(m.arm), m.subject): m for m in reach.misses}
    out = []
    for g, p in stated:
        try:
            arm = arm_of(g)
        except ExecutionError:
            arm = ""
        if arm not in robot.arms:
            out.append(Contradiction(g, p, f"the robot has no arm for '{g}' (arms: {', '.join(robot.arms)})"))
        elif p not in reach.objects:
            out.append(Contradiction(g, p, f"the skill script has no part or assembled part '{p}' to judge"))
        elif (g, p) in misses:
            out.append(Contradiction(g, p, misses[(g, p)].message()))
    return out
