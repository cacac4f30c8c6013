"""Plan execution as a library: plan checks, the scene's objects, the documents it writes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from domains.catalogue import load_catalogue
from domains.errors import InputError
from domains.skills import read_skill_script
from executor.execution import check_plan, execution_document, prepare
from executor.report import Cause, ExecutionReport, Failure, StepReport, write_report
from executor.tolerances import TOLERANCES
from planner.load import load_task
from planner.plans import parse_plan

ROOT = Path(__file__).resolve().parents[2]
DOMAIN = ROOT / "domains/assembly/domain.pddl"
PROBLEM = ROOT / "domains/assembly/problems/paper.pddl"
PAPER = ROOT / "domains/assembly/scenarios/paper.json"


@pytest.fixture(scope="module")
def task():
    return load_task(DOMAIN, PROBLEM)


def test_an_action_the_domain_lacks_is_bad_input(task):
    with pytest.raises(InputError, match="not an action of domain 'assembly'") as err:
        check_plan(*task, parse_plan("(inserting bolt baseboard left-gripper)\n(stack a b)"), name="p.plan")
    assert err.value.exit_code == 2 and "step 2" in str(err.value)


def test_an_empty_plan_and_a_broken_precondition_are_bad_input_a_short_plan_runs(task):
    with pytest.raises(InputError, match="no steps"):
        check_plan(*task, parse_plan("; nothing\n"))
    with pytest.raises(InputError, match="not valid for the problem: step 1"):
        check_plan(*task, parse_plan("(hammering bolt baseboard hammer left-gripper)"))
    assert check_plan(*task, parse_plan("(inserting bolt baseboard left-gripper)")) is True


def test_prepare_grounds_then_asks_for_primitives_and_selects_the_scene():
    script, cat = read_skill_script(PAPER), load_catalogue()
    plan = parse_plan("(mount-tool hammer left-gripper workstation)\n(hammering bolt baseboard hammer left-gripper)")
    asked = []
    t = prepare(plan, script, cat, lambda: asked.append(1) or {"hammering": object()})
    assert asked == [1] and [s.action for s in t.steps] == ["mount-tool", "hammering"]
    assert t.objects[0] == "baseboard" and "hammer" in t.objects and all(o in cat for o in t.objects)
    with pytest.raises(Exception, match="no learned primitive for 'hammering'"):
        prepare(plan, script, cat, {})
    with pytest.raises(Exception, match="no robot skill|not"):  # grounding fails before primitives
        prepare(parse_plan("(pouring bolt baseboard left-gripper)"), script, cat, lambda: pytest.fail("asked"))


def test_documents_name_causes_as_strings_and_say_when_nothing_ran(tmp_path):
    step = StepReport(2, "(hammering ...)", "hammering", 3, False, Cause.TORQUE, "joint s1", 4.0, 1.0)
    failure = Failure(2, "hammering", Cause.TORQUE, "joint s1")
    rep = ExecutionReport(False, (step,), failure, 10.0, 2.0, 5.0, extra={"tolerances": TOLERANCES.to_json()})
    doc = execution_document([rep], seed=3, plan="p")
    assert doc["tolerances"] == TOLERANCES.to_json()
    assert doc["format"] == "pad.execution/1" and doc["seed"] == 3 and doc["success_rate"] == 0.0
    text = write_report(tmp_path / "r.json", doc).read_text()
    back = json.loads(text)
    assert back["steps"][0]["cause"] == "torque" and back["failure"]["cause"] == "torque"
    assert back["trials"][0]["format"] == "pad.execution-report/1"
    never = ExecutionReport.not_started(Failure(None, None, Cause.UNREACHABLE, "far", when="check")).to_json()
    assert "sim_time_s" not in never and never["failure"]["when"] == "check" and never["steps"] == []
