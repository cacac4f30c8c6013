"""What was done, checked against what the original problem allows (``pad validate``'s semantics).

The executed sequence (every step the robot ran, the replanned ones included) is checked over the
states the robot *observed* between the steps, S0 (before anything moved) .. Sn: a fault changes
the cell outside the plan (a part slips, a bolt is pulled out), so the states are the cell's, not
the actions' symbolic effects. Each action's precondition must hold in the state it ran in; each
hard constraint of the original problem (its ``sometime-before`` orderings above all) must hold
over S0..Sn, with planner.validate's trajectory semantics; the goal must hold in Sn. A replan may
thus not break a demonstrated ordering silently.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from domains.errors import InputError
from executor.replan import GroundAtom, formula_text, state_of
from planner.model import Domain, Problem
from planner.plans import PlanStep
from planner.validate import Timeline, instances, trajectory_holds
from planner.world import World


@dataclass(frozen=True)
class Verdict:
    """One hard constraint over the observed run: holds, and the state where it first fails (-1)."""

    constraint: str
    holds: bool
    state: int = -1


@dataclass(frozen=True)
class Audit:
    """The executed sequence's check: valid when every precondition, constraint and the goal hold."""

    valid: bool
    steps: int
    preconditions: tuple[str, ...]  # one line per step whose precondition did not hold
    constraints: tuple[Verdict, ...]
    goal: bool

    def to_json(self) -> dict[str, object]:
        """The report's ``audit`` object."""
        return {
            "valid": self.valid,
            "steps": self.steps,
            "preconditions": list(self.preconditions),
            "constraints": [
                {"constraint": v.constraint, "holds": v.holds, **({"state": v.state} if not v.holds else {})}
                for v in self.constraints
            ],
            "goal": self.goal,
        }

    def lines(self) -> list[str]:
        """Why the sequence is not valid, one line each (empty when it is)."""
        out = list(self.preconditions)
        out += [f"constraint violated at state {v.state}: {v.constraint}" for v in self.constraints if not v.holds]
        if not self.goal:
            out.append("the goal does not hold in the last observed state")
        return out


def audit(
    domain: Domain, problem: Problem, actions: Sequence[PlanStep], states: Sequence[frozenset[GroundAtom]]
) -> Audit:
    """Check ``actions`` (a_1..a_n) over the observed ``states`` (S0..Sn) against ``problem``."""
    if len(states) != len(actions) + 1:
        raise InputError(f"{len(actions)} executed steps need {len(actions) + 1} observed states, got {len(states)}")
    world = World(domain, problem)
    S = [state_of(s) for s in states]
    bad: list[str] = []
    for i, step in enumerate(actions, start=1):
        action = world.actions.get(step.name)
        if action is None:
            bad.append(f"step {i} {step}: unknown action '{step.name}'")
            continue
        try:
            binding = world.bind_action(action, step.args)
        except InputError as err:
            bad.append(f"step {i} {step}: {err}")
            continue
        if action.precondition is not None and not world.holds(action.precondition, S[i - 1], binding):
            bad.append(f"step {i} {step}: precondition not satisfied: "
                       f"{world.first_false(action.precondition, S[i - 1], binding)}")
    along = Timeline(world, S)
    verdicts: list[Verdict] = []
    for source in (domain.constraints, problem.constraints):
        for name, body, b in instances(source, {}, world):
            if name is not None:  # a preference: soft, not part of the check
                continue
            ok, where = trajectory_holds(world, body, S, b, along)
            verdicts.append(Verdict(formula_text(body), ok, -1 if ok else where))
    goal = problem.goal is None or world.holds(problem.goal, S[-1], {})
    valid = not bad and all(v.holds for v in verdicts) and goal
    return Audit(valid, len(actions), tuple(bad), tuple(verdicts), goal)
