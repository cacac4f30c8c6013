"""The assembly domain: its vocabulary and conventions, and the paper problem plans and validates."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from domains.vocabulary import ABILITY_FOR_ACTION, STATE_FOR_ACTION, TOOL_FOR_ACTION

ROOT = Path(__file__).resolve().parents[2] / "domains" / "assembly"
DOMAIN = ROOT / "domain.pddl"
PAPER = ROOT / "problems" / "paper.pddl"


@pytest.fixture(scope="module")
def problem():
    pytest.importorskip("unified_planning")
    from unified_planning.io import PDDLReader
    from unified_planning.shortcuts import get_environment

    get_environment().credits_stream = None
    return PDDLReader().parse_problem(str(DOMAIN), str(PAPER))


def test_requirements_are_pddl3_and_only_what_is_used() -> None:
    text = DOMAIN.read_text()
    req = re.search(r"\(:requirements([^)]*)\)", text)
    assert req is not None
    assert set(req.group(1).split()) == {
        ":strips", ":typing", ":negative-preconditions", ":disjunctive-preconditions",
        ":existential-preconditions", ":constraints",
    }
    assert all(re.search(rf"\({op}\s", text) for op in ("not", "or", "exists"))
    assert "forall" not in text and "when" not in text


def test_types_constants_and_action_signatures_follow_the_contract(problem) -> None:
    types = {t.name: (t.father.name if t.father else None) for t in problem.user_types}
    assert {"gripper", "tool", "part", "station", "state", "ability", "assembly"} <= set(types)
    assert types["assembly"] == "part"
    names = {o.name for o in problem.all_objects}
    assert set(STATE_FOR_ACTION.values()) <= names and set(ABILITY_FOR_ACTION.values()) <= names
    ability_names = set(ABILITY_FOR_ACTION.values())
    assert not ability_names & set(TOOL_FOR_ACTION) and not ability_names & {"screw", "hammer", "bolt", "nut"}
    sig = {a.name: [(p.name, p.type.name) for p in a.parameters] for a in problem.actions}
    for action, tool in TOOL_FOR_ACTION.items():
        expected = [("p", "part"), ("r", "part")] + ([("t", "tool")] if tool else []) + [("g", "gripper")]
        assert sig[action] == expected, action
    assert sig["mount-tool"] == [("t", "tool"), ("g", "gripper"), ("s", "station")]
    fluents = {f.name: [p.type.name for p in f.signature] for f in problem.fluents}
    assert fluents["part-state"] == ["part", "state"]
    assert fluents["tool-mounted"] == ["tool", "gripper"]
    assert fluents["gripper-can-reach"] == ["gripper", "part"]
    assert fluents["gripper-able"] == ["gripper", "ability"]


def _order(plan: list[str]) -> list[str]:
    return [s for s in plan if not s.startswith(("(mount-tool", "(unmount-tool"))]


@pytest.mark.parametrize("engine", ["fast-downward", pytest.param("pyperplan", marks=pytest.mark.slow)])
def test_paper_problem_plans_in_demonstrated_order_and_val_accepts(solve, val, engine: str) -> None:
    text = PAPER.read_text()
    plan = solve(text, engine)
    assert plan is not None
    assert _order(plan) == [
        "(inserting bolt baseboard left-gripper)",
        "(hammering bolt baseboard hammer left-gripper)",
        "(wrenching bolt baseboard wrench left-gripper)",
        "(aligning nut cp3 left-gripper)",
        "(inserting screw cp4 left-gripper)",
        "(screwing screw cp4 screwdriver left-gripper)",
    ]
    # Every tool action is preceded by mounting its tool on the gripper.
    for i, step in enumerate(plan):
        m = re.match(r"\((hammering|wrenching|screwing) \S+ \S+ (\S+) (\S+)\)", step)
        if m:
            mounts = [s for s in plan[:i] if s.startswith("(mount-tool") or s.startswith("(unmount-tool")]
            assert mounts[-1] == f"(mount-tool {m.group(2)} {m.group(3)} workstation)"
    assert val(text, plan)[0]


def test_val_rejects_plans_that_break_the_demonstrated_order_or_the_tools(val) -> None:
    text = PAPER.read_text()
    good = [
        "(inserting bolt baseboard left-gripper)",
        "(mount-tool hammer left-gripper workstation)",
        "(hammering bolt baseboard hammer left-gripper)",
        "(unmount-tool hammer left-gripper workstation)",
        "(mount-tool wrench left-gripper workstation)",
        "(wrenching bolt baseboard wrench left-gripper)",
        "(unmount-tool wrench left-gripper workstation)",
        "(aligning nut cp3 left-gripper)",
        "(inserting screw cp4 left-gripper)",
        "(mount-tool screwdriver left-gripper workstation)",
        "(screwing screw cp4 screwdriver left-gripper)",
    ]
    assert val(text, good) == (True, 11.0)
    wrench_first = good[:1] + good[4:7] + good[1:4] + good[7:]
    assert val(text, wrench_first)[0] is False  # sometime-before violated
    nut_too_early = good[:1] + ["(aligning nut cp3 left-gripper)"] + good[1:7] + good[8:]
    assert val(text, nut_too_early)[0] is False  # cp3 does not exist yet
    wrong_tool = [s.replace("hammering bolt baseboard hammer", "hammering bolt baseboard wrench") for s in good]
    assert val(text, wrong_tool)[0] is False
    two_tools = good[:2] + ["(mount-tool wrench left-gripper workstation)"] + good[2:]
    assert val(text, two_tools)[0] is False  # one tool per gripper
    inserting_with_tool = ["(mount-tool hammer left-gripper workstation)", "(inserting bolt baseboard left-gripper)"]
    assert val(text, inserting_with_tool)[0] is False
