"""Why a problem has no plan, in the user's own names (``pad explain``).

1. The delete relaxation (planner.reach) finds the goal atoms no sequence of actions can
   reach even when delete effects are ignored; planner.why traces each to the first
   precondition that stops it, and names the actions that can never apply.
2. When the relaxation reaches every goal, or the problem has hard constraints, a minimal
   conflicting subset of the hard constraints and goals is found by dropping them one at a
   time and re-checking (planner.conflicts).
3. Solvability itself is decided by the project's planner front end (planner.solve.plan).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

from planner.conflicts import Conflict, minimal_conflict
from planner.model import Atom, Domain, Formula, Problem
from planner.reach import Relaxed, explore, ground_goals
from planner.why import Reason, Why, text

#: Never-applicable actions listed in the text report (all of them are in the JSON).
SHOWN_ACTIONS = 20


@dataclass(frozen=True)
class DeadAction:
    """An action no state reachable under the delete relaxation lets apply, and why."""

    name: str
    reason: Reason

    def to_json(self) -> dict[str, object]:
        """The action and its reason as a JSON object."""
        return {"action": self.name, "reason": self.reason.to_json()}


@dataclass(frozen=True)
class Explanation:
    """The answer of ``pad explain``: status 'unsolvable' | 'solvable' | 'timeout' and why."""

    status: str
    goals: int  # goal conjuncts (top-level ``forall`` expanded)
    constrained: bool = False  # the problem has hard trajectory constraints
    unreachable: tuple[Reason, ...] = ()
    dead_actions: tuple[DeadAction, ...] = ()
    conflict: Conflict | None = None
    plan_length: int | None = None
    planner: str = ""
    time_s: float = 0.0
    notes: tuple[str, ...] = field(default=())

    def to_json(self) -> dict[str, object]:
        """The ``pad explain --json`` object."""
        return {
            "status": self.status,
            "goals": self.goals,
            "unreachable_goals": [r.to_json() for r in self.unreachable],
            "never_applicable_actions": [d.to_json() for d in self.dead_actions],
            "conflict": self.conflict.to_json() if self.conflict else None,
            "plan_length": self.plan_length,
            "planner": self.planner,
            "time_s": round(self.time_s, 3),
            "notes": list(self.notes),
        }

    def lines(self) -> list[str]:
        """The human report, one line each."""
        if self.status == "solvable":
            return [f"solvable: {self.planner} found a plan of {self.plan_length} steps"]
        if self.status == "timeout":
            return [f"timeout: {self.planner} found no plan and proved none impossible within the time limit",
                    *self.notes]
        out: list[str] = []
        ignoring = "delete effects and constraints" if self.constrained else "delete effects"
        if self.unreachable:
            n = len(self.unreachable)
            out.append(f"unsolvable: {n} of {self.goals} goal condition{'s' if self.goals != 1 else ''} "
                       f"{'is' if n == 1 else 'are'} unreachable, even ignoring {ignoring}:")
            for r in self.unreachable:
                out += r.lines(1)
        else:
            out.append(f"unsolvable: every goal condition is reachable when {ignoring} are ignored, "
                       "but no plan reaches them all")
        if self.conflict is not None:
            out += self.conflict.lines()
        if self.dead_actions:
            out.append(f"actions that can never be applied ({len(self.dead_actions)}):")
            for d in self.dead_actions[:SHOWN_ACTIONS]:
                body = d.reason.lines(0)
                out.append(f"  {d.name}: {body[0]}")
                out += ["  " + line for line in body[1:]]
            if len(self.dead_actions) > SHOWN_ACTIONS:
                out.append(f"  ... and {len(self.dead_actions) - SHOWN_ACTIONS} more (--json lists them all)")
        return out + list(self.notes)


def explain(domain: Domain, problem: Problem, *, planner: str = "fast-downward", timeout: float = 60.0,
            domain_file: str = "<domain>", problem_file: str = "<problem>") -> Explanation:
    """Decide whether (domain, problem) has a plan and, when not, say why (see the module doc)."""
    from planner.solve import plan

    t0 = time.perf_counter()
    deadline = t0 + timeout
    relaxed = explore(domain, problem)
    goals = ground_goals(relaxed)
    missing = [g for g in goals if not relaxed.holds(g, {})]
    why = Why(relaxed)
    unreachable = tuple(why.condition(g, {}, 0, frozenset()) for g in missing)
    dead = tuple(_dead_actions(relaxed))
    constrained = _has_hard_constraints(domain, problem)
    if not missing:
        # solvability does not depend on the metric; without it no time goes to optimising
        result = plan(domain, dataclasses.replace(problem, metric=None), planner=planner, timeout=max(1.0, deadline - time.perf_counter()),
                      optimise=False, domain_file=domain_file, problem_file=problem_file)
        if result.status == "solved":
            assert result.plan is not None
            return Explanation("solvable", len(goals), plan_length=len(result.plan.steps), planner=planner,
                               time_s=time.perf_counter() - t0)
        if result.status == "timeout":
            return Explanation("timeout", len(goals), dead_actions=dead, planner=planner,
                               time_s=time.perf_counter() - t0)
    conflict = None
    notes: tuple[str, ...] = ()
    if constrained or not missing:
        # the goals reached last in the relaxation are dropped first: the subset keeps the nearest
        kept = sorted((g for g in goals if not any(g is m for m in missing)),
                      key=lambda g: -_layer(relaxed, g))
        conflict = minimal_conflict(domain, problem, kept, planner=planner, deadline=deadline,
                                    known_unsolvable=not missing, domain_file=domain_file,
                                    problem_file=problem_file)
        if conflict is not None and not conflict.proven:
            notes = ("note: some re-checks ran out of time; the conflicting subset may not be minimal",)
    return Explanation("unsolvable", len(goals), constrained, unreachable, dead, conflict, planner=planner,
                       time_s=time.perf_counter() - t0, notes=notes)


def _dead_actions(relaxed: Relaxed) -> list[DeadAction]:
    why = Why(relaxed, max_depth=1)
    out = []
    from planner.reach import RULE

    for a in relaxed.domain.actions:
        if relaxed.fired.get(a.name) or a.name.startswith(RULE):
            continue
        reason = why.action(a, {}, depth=1)
        if reason is not None:
            out.append(DeadAction(a.name, reason))
    return out


def _layer(relaxed: Relaxed, goal: Formula) -> int:
    """The first relaxed layer of a ground goal atom (0 for other conditions)."""
    if isinstance(goal, Atom):
        return relaxed.layer.get((goal.pred, *goal.args), 0)
    return 0


def _has_hard_constraints(domain: Domain, problem: Problem) -> bool:
    from planner.compile import strip_preferences

    d, p = strip_preferences(domain, problem)
    return d.constraints is not None or p.constraints is not None


def goal_texts(goals: list[Formula]) -> list[str]:
    """Goal conditions as one-line PDDL."""
    return [text(g) for g in goals]
