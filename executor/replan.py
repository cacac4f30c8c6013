"""From an observation to a new problem and a new plan (the replanning half of executor.closed_loop).

The new problem is the original one with its ``:init`` rewritten from what the robot sees:

- the observed facts (``OBSERVED``): parts where they are (``part-at``), tools on the table
  (``tool-at``) or mounted (``tool-mounted``, ``gripper-has-tool``), the part states reached
  (``part-state``, executor.observe), and which gripper reaches which part where the parts are
  now (``gripper-can-reach``, executor.reach's needs at the observed poses, for the steps that
  remain). An unseen object gets none of these: a part that is missing is reached by no gripper;
- every other fact of the original ``:init`` as it was (mates, creates, tool kinds, abilities).

The goal is the original goal. Of the hard ``sometime-before φ ψ`` constraints, one whose φ holds
now is decided (it held when φ first became true, or it is violated and reported) and is dropped;
one whose φ does not hold now still applies and is kept, even when ψ held once and was undone
since (a bolt pulled out must be inserted again before it is hammered: the stricter reading is
still the original constraint over the whole run). Other constraints and preferences are kept as
written. Planning uses the project's front end (planner.solve.plan); when no plan remains,
planner.explain names why.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from domains.catalogue import Catalogue
from domains.se3 import FloatArray, inv_T, rotation_angle
from domains.skills import SkillScript
from executor.observe import Observation
from executor.reach import Need, Op, ReachModel, above_need, gripper_of, op_needs
from learning.primitives import Primitive
from planner.fmt import format_tree
from planner.model import And, Atom, Domain, Formula, Problem, Trajectory
from planner.world import State, World
from planner.writer import formula_node

GroundAtom = tuple[str, ...]

#: The assembly domain's predicates an observation of the cell decides.
OBSERVED = ("part-at", "tool-at", "tool-mounted", "gripper-has-tool", "part-state", "gripper-can-reach")
#: A pose observed this close (m, rad) to the one reach was last judged at is judged the same.
SAME_POSE = (0.003, np.deg2rad(2.0))


def objects_of(problem: Problem, kind: str) -> list[str]:
    """The problem's objects of one declared type (``gripper``, ``tool``, ``station`` ...)."""
    return [o.name for o in problem.objects if kind in o.types]


def static_atoms(problem: Problem) -> frozenset[GroundAtom]:
    """The original ``:init`` facts no observation decides (kept in every new problem)."""
    return frozenset((f.pred, *f.args) for f in problem.init if isinstance(f, Atom) and f.pred not in OBSERVED)


def observed_atoms(obs: Observation, problem: Problem, reach: Mapping[str, Iterable[str]]) -> frozenset[GroundAtom]:
    """The observed facts of ``obs`` in the problem's names (objects the problem lacks are left out)."""
    names = {o.name for o in problem.objects}
    stations = objects_of(problem, "station")
    station = stations[0] if stations else "workstation"
    parts = set(objects_of(problem, "part")) | set(objects_of(problem, "assembly"))
    tools = set(objects_of(problem, "tool"))
    mounted = {tool: gripper_of(arm) for arm, tool in obs.mounted.items() if gripper_of(arm) in names}
    out: set[GroundAtom] = set()
    for oid in obs.poses:
        if oid in tools and oid not in mounted:
            out.add(("tool-at", oid, station))
        elif oid in parts:
            out.add(("part-at", oid, station))
    for tool, g in mounted.items():
        if tool in tools:
            out |= {("tool-mounted", tool, g), ("gripper-has-tool", g)}
    for part, states in obs.states.items():
        if part in parts:
            out |= {("part-state", part, s) for s in states}
    for g, reached in reach.items():
        if g in names:
            out |= {("gripper-can-reach", g, p) for p in reached if p in parts}
    return frozenset(out)


def dynamic(atoms: Iterable[GroundAtom]) -> frozenset[GroundAtom]:
    """The observed facts among ``atoms``."""
    return frozenset(a for a in atoms if a[0] in OBSERVED)


def state_of(atoms: Iterable[GroundAtom]) -> State:
    """A planner state of ground atoms (the assembly domain has no numeric fluents)."""
    return State(frozenset(atoms), {})


# ---- reach where the parts are now ------------------------------------------------------------


class ObservedReach:
    """Which gripper reaches which part at the observed poses, for the script steps that remain.

    A pose within ``SAME_POSE`` of the one last judged is judged at that one, so marker noise
    alone reuses the reach model's cached IK answers.
    """

    def __init__(
        self,
        model: ReachModel,
        catalogue: Catalogue,
        script: SkillScript,
        primitives: Mapping[str, Primitive],
        arms: Sequence[str],
    ) -> None:
        self.model, self.catalogue, self.script, self.primitives = model, catalogue, script, primitives
        self.arms = tuple(arms)
        self._judged: dict[str, FloatArray] = {}
        self.refused: set[tuple[str, str]] = set()  # (gripper, part) a step's motion proved unreachable

    def _pose(self, oid: str, T: FloatArray) -> FloatArray:
        old = self._judged.get(oid)
        if old is not None:
            d = inv_T(old) @ T
            if np.linalg.norm(d[:3, 3]) <= SAME_POSE[0] and rotation_angle(d) <= SAME_POSE[1]:
                return old
        self._judged[oid] = np.asarray(T, dtype=float)
        return self._judged[oid]

    def needs(self, obs: Observation) -> dict[str, list[Need]]:
        """Per part and composite, what an arm must be able to do to reach it from here on."""
        now = {k: self._pose(k, T) for k, T in obs.poses.items()}
        needs: dict[str, list[Need]] = {}
        after: dict[str, FloatArray] = {}  # composite -> its part's pose once the step is done
        done_by_part = {p: len(s) for p, s in obs.states.items()}
        seen_by_part: dict[str, int] = {}
        for i, st in enumerate(self.script.steps, start=1):
            k = seen_by_part.get(st.part, 0)
            seen_by_part[st.part] = k + 1
            frame = self.script.base_of(st.reference)
            if st.part not in now or frame not in now:
                needs.setdefault(st.part, [])
                continue
            goal = np.asarray(st.state.matrix, dtype=float)
            if k < done_by_part.get(st.part, 0):  # reached already: the composite is where the part is
                after[st.result] = now[st.part]
                continue
            if st.action in self.primitives:
                op = Op(i, f"({st.action} {st.part} {st.reference})", st.action, st.part, st.tool, goal,
                        now[st.part], now[frame])
                needs.setdefault(st.part, []).append(op_needs(op, self.catalogue, self.primitives))
            now[st.part] = now[frame] @ goal
            after[st.result] = now[st.part]
        for p in self.script.parts():
            if p in obs.poses and not needs.get(p):  # nothing left to do on it: the pose above it
                needs[p] = [above_need(p, f"the pose above {p}", now[p], self.catalogue.get(p))]
        for st in self.script.steps:
            if st.result in after:
                needs[st.result] = [above_need(st.result, f"the pose above {st.result}", after[st.result],
                                               self.catalogue.get(st.part))]
        return needs

    def reach(self, obs: Observation) -> dict[str, tuple[str, ...]]:
        """gripper -> the parts and composites it reaches now (unseen parts: none)."""
        needs = self.needs(obs)
        out: dict[str, tuple[str, ...]] = {}
        for arm in self.arms:
            g = gripper_of(arm)
            got = [obj for obj, listed in needs.items()
                   if listed and (g, obj) not in self.refused and all(self.model.meets(arm, n) is None for n in listed)]
            out[g] = tuple(got)
        return out


# ---- constraints ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Ordering:
    """A hard ``sometime-before φ ψ`` and its verdict so far: 'open', 'satisfied' or 'violated'."""

    text: str
    verdict: str


def _hard_constraints(f: Formula | None) -> list[Formula]:
    if f is None:
        return []
    if isinstance(f, And):
        return [g for a in f.args for g in _hard_constraints(a)]
    return [f]


def remaining_constraints(
    domain: Domain, problem: Problem, history: Sequence[frozenset[GroundAtom]]
) -> tuple[Formula | None, list[Ordering]]:
    """The constraints a new problem keeps after the observed states ``history`` (last: now),
    and the verdict of each hard sometime-before so far (see the module doc)."""
    world = World(domain, problem)
    states = [state_of(h) for h in history]
    kept: list[Formula] = []
    verdicts: list[Ordering] = []
    for f in _hard_constraints(problem.constraints):
        if not (isinstance(f, Trajectory) and f.op == "sometime-before"):
            kept.append(f)  # preferences and other operators: as written
            continue
        phi, psi = f.args
        text = formula_text(f)
        if not world.holds(phi, states[-1], {}):
            kept.append(f)
            verdicts.append(Ordering(text, "open"))
            continue
        first_phi = next(i for i, s in enumerate(states) if world.holds(phi, s, {}))
        ok = any(world.holds(psi, s, {}) for s in states[:first_phi])
        verdicts.append(Ordering(text, "satisfied" if ok else "violated"))
    constraints: Formula | None = None
    if kept:
        constraints = kept[0] if len(kept) == 1 else And(tuple(kept))
    return constraints, verdicts


def problem_for(
    domain: Domain,
    problem: Problem,
    history: Sequence[frozenset[GroundAtom]],
    *,
    name: str | None = None,
    goal: Formula | None = None,
) -> tuple[Problem, list[Ordering]]:
    """The new problem: the original with the believed state ``history[-1]`` as ``:init`` (static
    facts as the original has them), the original goal (or ``goal``), the constraints that still apply."""
    init = sorted(static_atoms(problem) | dynamic(history[-1]), key=_init_order)
    constraints, verdicts = remaining_constraints(domain, problem, history)
    new = dataclasses.replace(
        problem,
        name=name or problem.name,
        init=tuple(Atom(a[0], tuple(a[1:])) for a in init),
        goal=goal if goal is not None else problem.goal,
        constraints=constraints,
    )
    return new, verdicts


def _init_order(a: GroundAtom) -> tuple[int, GroundAtom]:
    """Observed facts first, in OBSERVED's order, then the static ones (a readable :init)."""
    return (OBSERVED.index(a[0]) if a[0] in OBSERVED else len(OBSERVED), a)


def initial_atoms(problem: Problem) -> frozenset[GroundAtom]:
    """Every ground atom of a problem's ``:init``."""
    return frozenset((f.pred, *f.args) for f in problem.init if isinstance(f, Atom))


def formula_text(f: Formula) -> str:
    """A formula as one line of PDDL."""
    return " ".join(format_tree((formula_node(f),)).split())
