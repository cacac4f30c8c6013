"""Build a PDDL 3.0 problem for `domains/assembly/domain.pddl` from skill scripts.

Objects by type (grippers, tools, single parts, assembled parts, stations); init: every
single part and tool at the (first) station, each gripper reaching the parts the robot's
geometry lets it reach (``reach``, computed on the executor side: this package imports no
sibling), able to do every action with a learned primitive, tool kinds, which part mates with which reference and
which step creates which assembled part; goal: the part states the demonstrations reach;
constraints: `sometime-before` for dependent steps. With several demonstrations an ordering
seen in all of them is hard, one seen in a majority (> 50 %) is a preference whose violation
the metric counts. Output is deterministic (the order of first appearance).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from domains.errors import InputError
from domains.skills import SkillScript
from domains.vocabulary import (
    ABILITY_FOR_ACTION,
    NAME_RE,
    STATE_FOR_ACTION,
    TOOL_FOR_ACTION,
    composite_index,
)

#: The domain's constants (a problem object may not reuse their names).
DOMAIN_CONSTANTS = frozenset(STATE_FOR_ACTION.values()) | frozenset(ABILITY_FOR_ACTION.values())

Fact = tuple[str, str]  # (part, state): the PDDL atom (part-state part state)


@dataclass(frozen=True)
class Ordering:
    """`after` may only become true once `before` has been: (sometime-before after before)."""

    after: Fact
    before: Fact
    votes: int
    demos: int

    @property
    def hard(self) -> bool:
        """Seen in every demonstration."""
        return self.votes == self.demos


@dataclass(frozen=True)
class _Demo:
    facts: tuple[Fact, ...]               # part states in the order first reached
    deps: frozenset[tuple[Fact, Fact]]    # (after, before) pairs of dependent steps
    mates: tuple[tuple[str, str], ...]    # (part, reference) with canonical composite names


def build_problem(
    scripts: SkillScript | Sequence[SkillScript],
    *,
    name: str = "demo",
    grippers: Sequence[str] = ("left-gripper",),
    stations: Sequence[str] = ("workstation",),
    primitives: Iterable[str] | None = None,
    reach: Mapping[str, Iterable[str]] | None = None,
) -> str:
    """PDDL 3.0 problem text for the assembly domain from one or several demonstrations.

    primitives: the actions that have a learned primitive (grippers are able to do only
    those); None means every action. reach: gripper -> the parts (single and assembled, as
    the problem names them) it can reach; a gripper not in it reaches none. None states reach
    of every part by every gripper (no geometry known: the planner's view only).
    """
    demos_in = [scripts] if isinstance(scripts, SkillScript) else list(scripts)
    if not demos_in:
        raise InputError("build_problem needs at least one skill script")
    _check_name(name, "problem name")
    grippers = _names(grippers, "gripper")
    stations = _names(stations, "station")
    actions = _actions(primitives)
    g = _gather(demos_in)
    n = len(g.demos)
    # Goal: the part states a strict majority of the demonstrations reach (all, for one).
    counts: dict[Fact, int] = {}
    for d in g.demos:
        for f in d.facts:
            counts[f] = counts.get(f, 0) + 1
    goal = [f for f, c in counts.items() if 2 * c > n]
    votes = _orderings(g.demos)
    hard = [o for o in votes if o.hard]
    soft = [o for o in votes if not o.hard]
    _check_unique(list(g.parts) + list(g.tools) + list(g.composites.values()) + list(grippers) + list(stations))
    reachable = _reach(reach, grippers, list(g.parts) + list(g.creates))

    lines = [f"(define (problem {name})", "  (:domain assembly)"]
    if soft:
        lines.append("  (:requirements :preferences)")
    lines += _objects_lines(g, grippers, stations)
    lines.append("  (:init")
    lines += [f"    {fact}" for fact in _init_facts(g, grippers, stations[0], actions, reachable)]
    lines[-1] += ")"
    # The layout is `pad fmt`'s canonical one, so generated problems pass `pad fmt --check`.
    lines += ["  (:goal", "    (and"]
    lines += [f"      (part-state {p} {s})" for p, s in goal]
    lines[-1] += "))"
    lines += _constraint_lines(hard, soft)
    lines[-1] += ")"
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class _Gathered:
    """The objects and facts of all demonstrations, in first-seen order."""

    parts: dict[str, None]
    tools: dict[str, None]
    tool_for: dict[tuple[str, str], None]
    composites: dict[Fact, str]  # creating fact -> canonical cp name
    creates: dict[str, Fact]
    demos: list[_Demo]
    mates: dict[tuple[str, str], None]


def _gather(demos_in: Sequence[SkillScript]) -> _Gathered:
    parts: dict[str, None] = {}
    tools: dict[str, None] = {}
    tool_for: dict[tuple[str, str], None] = {}
    composites: dict[Fact, str] = {}
    creates: dict[str, Fact] = {}
    demos: list[_Demo] = []
    for script in demos_in:
        for p in script.parts():
            parts.setdefault(p, None)
        for t in script.tools():
            tools.setdefault(t, None)
            for a in [a for a, tt in TOOL_FOR_ACTION.items() if tt == t]:
                tool_for.setdefault((t, ABILITY_FOR_ACTION[a]), None)
        demos.append(_demo(script, composites, creates, tool_for))
    mates: dict[tuple[str, str], None] = {}
    for d in demos:
        for m in d.mates:
            mates.setdefault(m, None)
    return _Gathered(parts, tools, tool_for, composites, creates, demos, mates)


def _objects_lines(g: _Gathered, grippers: Sequence[str], stations: Sequence[str]) -> list[str]:
    lines = ["  (:objects", f"    {' '.join(grippers)} - gripper"]
    if g.tools:
        lines.append(f"    {' '.join(g.tools)} - tool")
    lines.append(f"    {' '.join(g.parts)} - part")
    if g.creates:
        lines.append(f"    {' '.join(g.creates)} - assembly")
    lines.append(f"    {' '.join(stations)} - station)")
    return lines


def _init_facts(g: _Gathered, grippers: Sequence[str], station: str, actions: Sequence[str],
                reachable: set[tuple[str, str]]) -> list[str]:
    every_part = list(g.parts) + list(g.creates)
    tools = list(g.tools)
    init = [f"(part-at {p} {station})" for p in g.parts]
    init += [f"(tool-at {t} {station})" for t in tools]
    init += [f"(gripper-can-reach {gr} {p})" for gr in grippers for p in every_part if (gr, p) in reachable]
    init += [f"(gripper-able {gr} {ABILITY_FOR_ACTION[a]})" for gr in grippers for a in actions]
    init += [f"(tool-for {t} {a})" for (t, a) in sorted(g.tool_for, key=lambda k: (tools.index(k[0]), k[1]))]
    init += [f"(part-ready {p})" for p in g.parts]
    init += [f"(mates {p} {r})" for (p, r) in g.mates]
    init += [f"(creates {c} {p} {s})" for c, (p, s) in g.creates.items()]
    return init


def _constraint_lines(hard: Sequence[Ordering], soft: Sequence[Ordering]) -> list[str]:
    """The (:constraints ...) block (hard orderings, then soft ones as preferences) and the metric."""
    lines: list[str] = []
    if hard or soft:
        lines += ["  (:constraints", "    (and"]
        for o in hard:
            lines.append(f"      {_sometime_before(o)}")
        for k, o in enumerate(soft, start=1):
            lines.append(f"      ; seen in {o.votes} of {o.demos} demonstrations")
            lines.append(f"      (preference order-{k} {_sometime_before(o)})")
        lines[-1] += "))"
    if soft:
        terms = [f"(is-violated order-{k})" for k in range(1, len(soft) + 1)]
        metric = terms[0] if len(terms) == 1 else f"(+ {' '.join(terms)})"
        lines.append(f"  (:metric minimize {metric})")
    return lines


def orderings(scripts: SkillScript | Sequence[SkillScript]) -> list[Ordering]:
    """The ordering votes build_problem uses: hard ones first, then by votes, stable."""
    demos_in = [scripts] if isinstance(scripts, SkillScript) else list(scripts)
    composites: dict[Fact, str] = {}
    creates: dict[str, Fact] = {}
    tool_for: dict[tuple[str, str], None] = {}
    return _orderings([_demo(s, composites, creates, tool_for) for s in demos_in])


# ---------------------------------------------------------------------------------------------


def _demo(
    script: SkillScript,
    composites: dict[Fact, str],
    creates: dict[str, Fact],
    tool_for: dict[tuple[str, str], None],
) -> _Demo:
    """One demonstration as facts, dependency pairs and mates, naming composites canonically.

    A composite is identified by the part state whose step created it, so cp3 of one
    demonstration and cp2 of another are the same object when both came from (bolt
    wrenched-to-angle); it keeps the name its first demonstration gave it when that name is
    free. A step whose part state was already reached earlier in the same demonstration (a
    repeated action) adds nothing; its cp name stands for the first one.
    """
    local: dict[str, str] = {}  # this script's cp name -> canonical name
    facts: list[Fact] = []
    step_fact: list[Fact | None] = []
    mates: dict[tuple[str, str], None] = {}
    for step in script.steps:
        ref = local.get(step.reference, step.reference)
        part = local.get(step.part, step.part)
        fact = (part, STATE_FOR_ACTION[step.action])
        if fact not in composites:
            # Keep the script's own name when it is free (so one demonstration keeps cp1..cpN),
            # else the next unused number.
            cname = step.result
            if cname in creates:
                cname = f"cp{max(composite_index(c) for c in creates) + 1}"
            composites[fact] = cname
            creates[cname] = fact
        local[step.result] = composites[fact]
        if step.tool is not None:
            tool_for.setdefault((step.tool, ABILITY_FOR_ACTION[step.action]), None)
        mates.setdefault((part, ref), None)
        if fact in facts:
            step_fact.append(None)
            continue
        facts.append(fact)
        step_fact.append(fact)
    deps: set[tuple[Fact, Fact]] = set()
    for j, sj in enumerate(script.steps):
        fj = step_fact[j]
        if fj is None:
            continue
        for i in range(j):
            fi = step_fact[i]
            if fi is None or fi == fj:
                continue
            si = script.steps[i]
            # Same part, or j builds on the composite i created (as reference, or as the part
            # moved: the contract names the reference; a moved composite needs it as much).
            if si.part == sj.part or si.result in (sj.reference, sj.part):
                deps.add((fj, fi))
    return _Demo(tuple(facts), frozenset(deps), tuple(mates))


def _orderings(demos: list[_Demo]) -> list[Ordering]:
    n = len(demos)
    order: dict[tuple[Fact, Fact], int] = {}
    first_seen: dict[tuple[Fact, Fact], tuple[int, int, int]] = {}
    for di, d in enumerate(demos):
        pos = {f: k for k, f in enumerate(d.facts)}
        for pair in d.deps:
            order[pair] = order.get(pair, 0) + 1
            first_seen.setdefault(pair, (di, pos[pair[0]], pos[pair[1]]))
    pairs = sorted(order, key=lambda p: first_seen[p])
    hard = [p for p in pairs if order[p] == n]
    soft = [p for p in pairs if order[p] < n and 2 * order[p] > n]
    hard_reduced = _transitive_reduction(hard)
    closure = _closure(hard)
    soft = [p for p in soft if p not in closure]  # already implied by the hard orderings
    out = [Ordering(a, b, order[(a, b)], n) for a, b in hard_reduced]
    out += [Ordering(a, b, order[(a, b)], n) for a, b in soft]
    return out


def _closure(pairs: list[tuple[Fact, Fact]]) -> set[tuple[Fact, Fact]]:
    succ: dict[Fact, set[Fact]] = {}
    for a, b in pairs:
        succ.setdefault(a, set()).add(b)
    out: set[tuple[Fact, Fact]] = set()
    for start in succ:
        stack, seen = list(succ[start]), set()
        while stack:
            x = stack.pop()
            if x in seen:
                continue
            seen.add(x)
            out.add((start, x))
            stack.extend(succ.get(x, ()))
    return out


def _transitive_reduction(pairs: list[tuple[Fact, Fact]]) -> list[tuple[Fact, Fact]]:
    """Drop (a, c) when a path a -> b -> ... -> c exists: sometime-before chains imply it."""
    succ: dict[Fact, set[Fact]] = {}
    for a, b in pairs:
        succ.setdefault(a, set()).add(b)
    keep = []
    for a, c in pairs:
        stack = [b for b in succ.get(a, ()) if b != c]
        seen: set[Fact] = set()
        implied = False
        while stack and not implied:
            x = stack.pop()
            if x in seen:
                continue
            seen.add(x)
            nxt = succ.get(x, set())
            implied = c in nxt
            stack.extend(nxt)
        if not implied:
            keep.append((a, c))
    return keep


def _sometime_before(o: Ordering) -> str:
    (pa, sa), (pb, sb) = o.after, o.before
    return f"(sometime-before (part-state {pa} {sa}) (part-state {pb} {sb}))"


def _check_name(name: str, what: str) -> None:
    if not isinstance(name, str) or not NAME_RE.match(name):
        raise InputError(
            f"{what} {name!r} is not a valid PDDL name (lower-case letters, digits, '-', '_', starting with a letter)"
        )


def _names(names: Sequence[str], what: str) -> list[str]:
    if isinstance(names, str):
        names = (names,)
    out = list(dict.fromkeys(names))
    if not out:
        raise InputError(f"give at least one {what}")
    for n in out:
        _check_name(n, what)
    return out


def _reach(
    reach: Mapping[str, Iterable[str]] | None, grippers: list[str], every_part: list[str]
) -> set[tuple[str, str]]:
    """The (gripper, part) pairs to state; InputError for names the problem does not have."""
    if reach is None:
        return {(g, p) for g in grippers for p in every_part}
    known = set(every_part)
    out: set[tuple[str, str]] = set()
    for g, ps in reach.items():
        if g not in grippers:
            raise InputError(f"reach names gripper '{g}', which the problem does not have; grippers: {', '.join(grippers)}")
        for p in ps:
            if p not in known:
                raise InputError(f"reach names part '{p}', which the problem does not have; parts: {', '.join(every_part)}")
            out.add((g, p))
    return out


def _actions(primitives: Iterable[str] | None) -> list[str]:
    if primitives is None:
        return list(ABILITY_FOR_ACTION)
    given = list(primitives)
    for a in given:
        if a not in ABILITY_FOR_ACTION:
            raise InputError(f"unknown action '{a}' in primitives; known: {', '.join(ABILITY_FOR_ACTION)}")
    return [a for a in ABILITY_FOR_ACTION if a in given]  # the domain's order


def _check_unique(names: list[str]) -> None:
    seen: set[str] = set()
    for n in names:
        if n in DOMAIN_CONSTANTS:
            raise InputError(f"object name '{n}' is a constant of the assembly domain; rename it")
        if n in seen:
            raise InputError(f"object name '{n}' is used twice (as part, tool, gripper or station)")
        seen.add(n)
