"""build_problem: the paper problem, orderings, majority-vote preferences, and bad arguments."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from domains.errors import InputError
from domains.problem import build_problem, orderings
from domains.skills import Skill, SkillScript, read_skill_script
from domains.state import AssemblyState

ROOT = Path(__file__).resolve().parents[2] / "domains" / "assembly"
PAPER_JSON = ROOT / "scenarios" / "paper.json"
PAPER_PDDL = ROOT / "problems" / "paper.pddl"


@pytest.fixture(scope="module")
def paper() -> SkillScript:
    return read_skill_script(PAPER_JSON)


def _nut_first(paper: SkillScript) -> SkillScript:
    """The paper's assembly with the nut aligned on the bare board before the bolt steps."""
    st = paper.steps
    steps = [
        Skill("aligning", None, "nut", "baseboard", "cp1", AssemblyState.from_mm_deg((-45, 0, 0))),
        Skill("inserting", None, "bolt", "baseboard", "cp2", st[0].state),
        Skill("hammering", "hammer", "bolt", "baseboard", "cp3", st[1].state),
        Skill("wrenching", "wrench", "bolt", "baseboard", "cp4", st[2].state),
        Skill("inserting", None, "screw", "cp1", "cp5", st[4].state),
        Skill("screwing", "screwdriver", "screw", "cp1", "cp6", st[5].state),
    ]
    return SkillScript(steps, paper.objects)


def _section(text: str, head: str) -> str:
    start = text.index(f"({head}")
    depth = 0
    for i in range(start, len(text)):
        depth += {"(": 1, ")": -1}.get(text[i], 0)
        if depth == 0:
            return text[start : i + 1]
    raise AssertionError(head)


def test_bundled_paper_pddl_is_build_problem_of_paper_json(paper: SkillScript) -> None:
    body = "".join(line + "\n" for line in PAPER_PDDL.read_text().splitlines() if not line.startswith(";"))
    assert body == build_problem(paper, name="paper")


def test_paper_problem_has_objects_goals_and_reduced_orderings(paper: SkillScript) -> None:
    text = build_problem(paper, name="paper")
    assert "cp1 cp2 cp3 cp4 cp5 cp6 - assembly" in text and "baseboard bolt nut screw - part" in text
    goal = _section(text, ":goal")
    assert re.findall(r"\(part-state ([a-z-]+) ([a-z-]+)\)", goal) == [
        ("bolt", "inserted"), ("bolt", "hammered-in"), ("bolt", "wrenched-to-angle"),
        ("nut", "aligned"), ("screw", "inserted"), ("screw", "screwed-in"),
    ]
    cons = re.findall(r"\(sometime-before \(part-state ([a-z-]+) ([a-z-]+)\) \(part-state ([a-z-]+) ([a-z-]+)\)\)", _section(text, ":constraints"))
    # Dependent steps: (1,2) (1,3) (2,3) same part, (3,4) (4,5) (4,6) composites, (5,6) same part;
    # the implied (1,3) and (4,6) are left out.
    assert cons == [
        ("bolt", "hammered-in", "bolt", "inserted"),
        ("bolt", "wrenched-to-angle", "bolt", "hammered-in"),
        ("nut", "aligned", "bolt", "wrenched-to-angle"),
        ("screw", "inserted", "nut", "aligned"),
        ("screw", "screwed-in", "screw", "inserted"),
    ]
    init = _section(text, ":init")
    assert "(creates cp3 bolt wrenched-to-angle)" in init and "(mates nut cp3)" in init
    assert "(tool-for screwdriver can-screw)" in init and "(part-ready cp1)" not in init
    assert "preference" not in text and ":metric" not in text
    assert build_problem(paper, name="paper") == text  # deterministic


def test_built_problem_plans_in_order_and_validates(paper: SkillScript, solve, val) -> None:
    text = build_problem(paper, name="demo", grippers=("left-gripper", "right-gripper"))
    plan = solve(text)
    assert plan is not None and val(text, plan)[0]
    acts = [s.split()[0][1:] + " " + s.split()[1] for s in plan if not s.startswith(("(mount", "(unmount"))]
    assert acts.index("inserting bolt") < acts.index("hammering bolt") < acts.index("wrenching bolt")
    assert acts.index("wrenching bolt") < acts.index("aligning nut") < acts.index("inserting screw") < acts.index("screwing screw")


def test_missing_primitive_leaves_no_plan(paper: SkillScript, solve) -> None:
    text = build_problem(paper, primitives=["inserting", "aligning", "screwing", "wrenching"])
    assert "(gripper-able left-gripper can-hammer)" not in text
    assert "(gripper-able left-gripper can-wrench)" in text
    assert solve(text) is None


def test_majority_orderings_become_preferences(paper: SkillScript, val) -> None:
    scripts = [paper, paper, _nut_first(paper)]
    text = build_problem(scripts, name="vote")
    assert "(:requirements :preferences)" in text
    assert re.findall(r"\(preference (\S+) \(sometime-before \(part-state (\S+) (\S+)\)", text) == [
        ("order-1", "nut", "aligned")
    ]
    assert "(:metric minimize (is-violated order-1))" in text
    # The nut-first demonstration names its composites as the others do (by what created them).
    assert "(mates nut baseboard)" in text and "(mates screw cp4)" in text and "cp7" not in text
    hard = [o for o in orderings(scripts) if o.hard]
    assert len(hard) == 4 and all(o.votes == 3 for o in hard)
    paper_plan = [
        "(inserting bolt baseboard left-gripper)", "(mount-tool hammer left-gripper workstation)",
        "(hammering bolt baseboard hammer left-gripper)", "(unmount-tool hammer left-gripper workstation)",
        "(mount-tool wrench left-gripper workstation)", "(wrenching bolt baseboard wrench left-gripper)",
        "(unmount-tool wrench left-gripper workstation)", "(aligning nut cp3 left-gripper)",
        "(inserting screw cp4 left-gripper)", "(mount-tool screwdriver left-gripper workstation)",
        "(screwing screw cp4 screwdriver left-gripper)",
    ]
    assert val(text, paper_plan) == (True, 0.0)
    nut_first = ["(aligning nut baseboard left-gripper)"] + [s for s in paper_plan if "aligning" not in s]
    assert val(text, nut_first) == (True, 1.0)  # allowed, but the preference is violated once


def test_minority_and_even_split_orderings_are_dropped(paper: SkillScript) -> None:
    alt = _nut_first(paper)
    one_of_three = build_problem([paper, alt, alt])
    assert "preference" not in one_of_three
    assert "(sometime-before (part-state nut aligned) (part-state bolt wrenched-to-angle))" not in one_of_three
    even = build_problem([paper, paper, alt, alt])
    assert "preference" not in even and ":metric" not in even


def test_repeated_action_in_a_demonstration_adds_no_cycle(paper: SkillScript) -> None:
    st = list(paper.steps[:3])
    again = Skill("hammering", "hammer", "bolt", "baseboard", "cp4", st[1].state)
    text = build_problem(SkillScript(st + [again], paper.objects))
    assert "(sometime-before (part-state bolt hammered-in) (part-state bolt wrenched-to-angle))" not in text
    assert text.count("(part-state bolt hammered-in)") == 3  # goal + two constraints
    assert "cp1 cp2 cp3 - assembly" in text  # the repeat's cp4 stands for cp2


def test_composites_keep_the_first_demonstrations_names(paper: SkillScript) -> None:
    st = list(paper.steps)
    again = Skill("hammering", "hammer", "bolt", "baseboard", "cp3", st[1].state)
    rest = [Skill(s.action, s.tool, s.part, {"cp3": "cp4", "cp4": "cp5"}.get(s.reference, s.reference),
                  f"cp{i + 2}", s.state) for i, s in enumerate(st[2:], start=2)]
    text = build_problem(SkillScript(st[:2] + [again] + rest, paper.objects))
    assert "cp1 cp2 cp4 cp5 cp6 cp7 - assembly" in text
    assert "(mates nut cp4)" in text and "(creates cp4 bolt wrenched-to-angle)" in text
    other = _nut_first(paper)  # its cp1 (nut aligned) is the paper's cp4
    text = build_problem([paper, other])
    assert "cp1 cp2 cp3 cp4 cp5 cp6 - assembly" in text and "(mates screw cp4)" in text


def test_rejects_bad_names_and_arguments(paper: SkillScript) -> None:
    with pytest.raises(InputError, match="gripper 'Left' is not a valid PDDL name"):
        build_problem(paper, grippers=("Left",))
    with pytest.raises(InputError, match="give at least one station"):
        build_problem(paper, stations=())
    with pytest.raises(InputError, match="unknown action 'hamering' in primitives; known: inserting"):
        build_problem(paper, primitives=["hamering"])
    with pytest.raises(InputError, match="'bolt' is used twice"):
        build_problem(paper, stations=("bolt",))
    with pytest.raises(InputError, match="'inserted' is a constant of the assembly domain"):
        build_problem(paper, grippers=("inserted",))
    with pytest.raises(InputError, match="at least one skill script"):
        build_problem([])


def test_moving_a_composite_depends_on_the_step_that_made_it(paper: SkillScript) -> None:
    st = paper.steps
    steps = [
        Skill("inserting", None, "bolt", "baseboard", "cp1", st[0].state),
        Skill("aligning", None, "cp1", "nut", "cp2", AssemblyState.from_mm_deg((0, 0, 12))),
    ]
    text = build_problem(SkillScript(steps, paper.objects))
    assert "(sometime-before (part-state cp1 aligned) (part-state bolt inserted))" in text
    assert "(mates cp1 nut)" in text and "(part-state cp1 aligned)" in _section(text, ":goal")


def test_reach_states_only_the_given_facts(paper: SkillScript) -> None:
    reach = {"left-gripper": ["bolt", "baseboard", "cp3"], "right-gripper": ["screw"]}
    text = build_problem(paper, name="p", grippers=("left-gripper", "right-gripper"), reach=reach)
    facts = re.findall(r"\(gripper-can-reach ([a-z-]+) ([a-z0-9-]+)\)", text)
    # problem order: grippers, then parts as the problem lists them
    assert facts == [("left-gripper", "baseboard"), ("left-gripper", "bolt"), ("left-gripper", "cp3"),
                     ("right-gripper", "screw")]
    assert "(gripper-able right-gripper can-screw)" in text


def test_reach_names_are_checked(paper: SkillScript) -> None:
    with pytest.raises(InputError, match="gripper 'right-gripper'"):
        build_problem(paper, reach={"right-gripper": ["bolt"]})
    with pytest.raises(InputError, match="part 'lid'"):
        build_problem(paper, reach={"left-gripper": ["lid"]})
