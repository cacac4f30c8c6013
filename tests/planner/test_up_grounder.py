"""The generic constraint route (unified-planning's TrajectoryConstraintsRemover) with partial static facts.

UP's grounder removes an object once per static precondition excluding it and fails when two
exclude the same one; the route hands UP one pre-joined static table per action instead.
"""

from __future__ import annotations

from planner.reader import load_text
from planner.solve import plan

DOMAIN = """(define (domain reach)
  (:requirements :strips :typing :constraints)
  (:types gripper part)
  (:predicates (can-reach ?g - gripper ?p - part) (mates ?p - part ?r - part) (done ?p - part))
  (:action put :parameters (?p - part ?r - part ?g - gripper)
    :precondition (and (can-reach ?g ?p) (can-reach ?g ?r) (mates ?p ?r))
    :effect (done ?p)))"""
# `lid` is reached by no gripper and mates with nothing: both static preconditions exclude it
PROBLEM = """(define (problem r1) (:domain reach)
  (:objects left right - gripper board bolt lid - part)
  (:init (can-reach left board) (can-reach right bolt) (can-reach right board) (mates bolt board))
  (:goal (done bolt))
  (:constraints (at-most-once (done bolt))))"""


def test_partial_reach_facts_through_the_generic_route() -> None:
    d, e1 = load_text(DOMAIN, file="d.pddl")
    p, e2 = load_text(PROBLEM, file="p.pddl")
    assert not e1 and not e2
    r = plan(d, p, planner="fast-downward", timeout=60)
    assert r.status == "solved", r
    assert r.compilation == "unified-planning TrajectoryConstraintsRemover"
    assert [str(s) for s in r.plan.steps] == ["(put bolt board right)"]
