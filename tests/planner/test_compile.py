"""planner.compile: the compiled classical task accepts exactly the plans the original accepts."""

from __future__ import annotations

from pathlib import Path

import pytest

from planner.compile import compile_constraints, strip_preferences
from planner.joins import compile_static_joins, static_predicates
from planner.load import load_task
from planner.plans import Plan, PlanStep, parse_plan
from planner.reader import load_text
from planner.strips import compile_disjunctions, compile_negative_preconditions, original_action
from planner.validate import validate

TASK_D = """(define (domain seq)
  (:requirements :strips :typing :negative-preconditions :constraints)
  (:types part)
  (:predicates (done ?p - part) (ok ?p - part))
  (:action work :parameters (?p - part) :precondition (and (ok ?p) (not (done ?p))) :effect (done ?p)))"""
TASK_P = """(define (problem s3) (:domain seq)
  (:objects a b c - part)
  (:init (ok a) (ok b) (ok c))
  (:goal (and (done a) (done b) (done c)))
  (:constraints (and (sometime-before (done b) (done a)) (sometime-before (done c) (done b)))))"""


def _task():  # type: ignore[no-untyped-def]
    d, _ = load_text(TASK_D)
    p, _ = load_text(TASK_P)
    return d, p


def _plan(text: str) -> Plan:
    return parse_plan(text)


@pytest.mark.parametrize(("text", "ok"), [("(work a)\n(work b)\n(work c)\n", True),
                                          ("(work a)\n(work c)\n(work b)\n", False),
                                          ("(work b)\n(work a)\n(work c)\n", False)])
def test_monitor_accepts_exactly_the_ordered_plans(text: str, ok: bool) -> None:
    d, p = _task()
    c = compile_constraints(d, p)
    assert c.monitored == 2 and not c.general
    assert validate(d, p, _plan(text)).valid is ok
    assert validate(c.domain, c.problem, _plan(text)).valid is ok  # the classical task agrees


def test_ordering_whose_target_holds_initially_is_impossible() -> None:
    d, p = _task()
    p2, _ = load_text(TASK_P.replace("(:init (ok a)", "(:init (done b) (ok a)"))
    assert compile_constraints(d, p2).impossible


def test_other_constraints_are_left_for_the_generic_route() -> None:
    d, _ = _task()
    p, _ = load_text(TASK_P.replace("(sometime-before (done c) (done b))", "(always (ok a))"))
    c = compile_constraints(d, p)
    assert c.monitored == 1 and len(c.general) == 1


def test_strips_compilation_keeps_plans_valid(repo_root: Path) -> None:
    prob = repo_root / "domains/assembly/problems/paper.pddl"
    if not prob.exists():
        pytest.skip("paper problem not in the repo yet")
    d, p = load_task(repo_root / "domains/assembly/domain.pddl", prob)
    c = compile_constraints(*strip_preferences(d, p))
    d2, p2 = compile_negative_preconditions(compile_disjunctions(c.domain), c.problem)
    d3, p3 = compile_static_joins(d2, p2)
    assert "mates" in static_predicates(d) and "part-state" not in static_predicates(d)
    assert any(a.name.startswith("inserting--pad") for a in d3.actions)
    # the original plan, rewritten with the split action that applies, validates on the compiled task
    import dataclasses
    import itertools

    from planner.solve import plan
    from planner.world import World

    res = plan(d, p, timeout=60)
    assert res.plan is not None
    world = World(d3, p3)
    no_goal = dataclasses.replace(p3, goal=None)
    steps: list[PlanStep] = []
    for s in res.plan.steps:
        options = [PlanStep(a.name, s.args + combo) for a in d3.actions if original_action(a.name) == s.name
                   for combo in itertools.product(*(world.objects_of(t.types) for t in a.params[len(s.args):]))]
        chosen = next(o for o in options if validate(d3, no_goal, Plan((*steps, o))).valid)
        steps.append(chosen)
    assert validate(d3, p3, Plan(tuple(steps))).valid
