"""Plan step -> what the robot does: the skill (Σi of the scripts), its primitive, objects and arm.

A plan step is ``(action ?p ?r ?g)`` or ``(action ?p ?r ?t ?g)`` of the assembly domain
(docs/formats.md, "Assembly domain"), or ``(mount-tool ?t ?g ?s)`` / ``(unmount-tool ?t ?g ?s)``. The skill is the
script step with the same action, part and reference; its state is the goal S'i of the step.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from domains.errors import ExecutionError, SkillScriptError
from domains.se3 import FloatArray
from domains.skills import SkillScript
from planner.plans import Plan, PlanStep

#: Actions the executor can run; the others have no robot skill here yet.
SKILL_ACTIONS = ("inserting", "aligning", "hammering", "wrenching", "screwing")
TOOL_ACTIONS = ("mount-tool", "unmount-tool")


@dataclass(frozen=True)
class GroundedStep:
    """One plan step made concrete (goal: (4,4) pose of ``part`` in ``frame``'s model frame, m)."""

    index: int  # 1-based position in the plan
    text: str  # the plan step, "(inserting bolt baseboard left-gripper)"
    action: str
    arm: str
    part: str | None = None
    reference: str | None = None
    frame: str | None = None  # the catalogue object whose model frame the reference has
    tool: str | None = None
    goal: FloatArray | None = None


def arm_of(gripper: str) -> str:
    """PDDL gripper object -> arm name: ``left-gripper`` -> ``left``."""
    name = gripper.lower()
    for arm in ("left", "right"):
        if name.startswith(arm):
            return arm
    raise ExecutionError(f"unknown gripper '{gripper}'; known: left-gripper, right-gripper")


def ground_step(index: int, step: PlanStep, script: SkillScript) -> GroundedStep:
    """Ground one plan step against the skill script; ExecutionError when it does not fit."""
    name, args = step.name.lower(), step.args
    if name in TOOL_ACTIONS:
        if len(args) != 3:
            raise ExecutionError(
                f"step {index} {step}: {name} takes (?t ?g ?s), got {len(args)} arguments"
            )
        return GroundedStep(index, str(step), name, arm_of(args[1]), tool=args[0])
    if name not in SKILL_ACTIONS:
        raise ExecutionError(
            f"step {index} {step}: no robot skill for '{name}'; known: {', '.join(SKILL_ACTIONS + TOOL_ACTIONS)}"
        )
    if len(args) == 3:
        part, ref, gripper, tool = args[0], args[1], args[2], None
    elif len(args) == 4:
        part, ref, tool, gripper = args
    else:
        raise ExecutionError(
            f"step {index} {step}: expected (?p ?r ?g) or (?p ?r ?t ?g), got {len(args)} arguments"
        )
    try:
        skill = script.step_for(name, part, ref)
        frame = script.base_of(ref)
    except SkillScriptError as err:
        raise ExecutionError(f"step {index} {step}: {err}") from None
    return GroundedStep(
        index,
        str(step),
        name,
        arm_of(gripper),
        part=part,
        reference=ref,
        frame=frame,
        tool=tool,
        goal=np.array(skill.state.matrix, dtype=float),
    )


def ground(plan: Plan, script: SkillScript) -> list[GroundedStep]:
    """Ground every step of a plan (raises on the first that does not fit)."""
    return [ground_step(i, s, script) for i, s in enumerate(plan.steps, start=1)]


def check_primitives(steps: list[GroundedStep], primitives: Mapping[str, object]) -> None:
    """ExecutionError naming the first step whose action has no learned primitive."""
    for s in steps:
        if s.action in SKILL_ACTIONS and s.action not in primitives:
            known = ", ".join(sorted(primitives)) or "none"
            raise ExecutionError(
                f"step {s.index} {s.text}: no learned primitive for '{s.action}'; learned: {known}"
            )
