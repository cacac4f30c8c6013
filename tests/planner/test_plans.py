"""Tests of planner.plans: IPC plan reading and writing."""

from __future__ import annotations

from pathlib import Path

import pytest

from domains.errors import InputError, PDDLSyntaxError
from planner.plans import Plan, PlanStep, format_plan, parse_plan, read_plan


def test_parses_plain_timestamped_and_commented_steps() -> None:
    plan = parse_plan("; a plan\n(Pick-Up A)\n\n0.000: (stack a b) [1]\n; cost = 2 (unit cost)\n")
    assert plan.steps == (PlanStep("pick-up", ("a",), 2), PlanStep("stack", ("a", "b"), 4))
    assert plan.cost == 2


def test_format_then_parse_is_identity_on_steps() -> None:
    plan = Plan((PlanStep("inserting", ("bolt", "baseboard", "left-gripper"), 1),), None)
    text = format_plan(plan)
    assert text == "(inserting bolt baseboard left-gripper)\n; cost = 1 (unit cost)\n"
    assert parse_plan(text).steps[0].args == ("bolt", "baseboard", "left-gripper")


def test_rejects_malformed_line_with_position() -> None:
    with pytest.raises(PDDLSyntaxError) as err:
        parse_plan("(a b)\n  (a (b))\n", file="p.plan")
    assert str(err.value).startswith("p.plan:2:3: error:")


def test_rejects_empty_step_and_binary() -> None:
    with pytest.raises(PDDLSyntaxError):
        parse_plan("()\n")
    with pytest.raises(PDDLSyntaxError):
        parse_plan("\x00\x01")


def test_read_plan_missing_file_is_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError):
        read_plan(tmp_path / "nope.plan")
