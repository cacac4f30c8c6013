"""Derived predicates: the ground, array-based fixpoint equals the definition, evaluated naively."""

from __future__ import annotations

import itertools
import random

import pytest

from domains.errors import UnsupportedFeature
from planner.derived import Deriver, strata
from planner.load import load_task
from planner.model import Atom, Domain, Problem
from planner.reader import load_text
from planner.world import State, World

DOMAIN = """(define (domain graph)
  (:requirements :strips :typing :negative-preconditions :disjunctive-preconditions :derived-predicates
                 :existential-preconditions :universal-preconditions :equality)
  (:types node)
  (:constants hub - node)
  (:predicates (edge ?a ?b - node) (on ?n - node) (reach ?a ?b - node) (isolated ?n - node)
               (covered) (joined ?a ?b - node))
  (:derived (reach ?a ?b - node) (or (and (on ?a) (edge ?a ?b))
                                     (exists (?c - node) (and (reach ?a ?c) (edge ?c ?b) (on ?c)))))
  (:derived (isolated ?n - node) (and (not (= ?n hub)) (not (reach hub ?n))))
  (:derived (covered) (forall (?n - node) (or (on ?n) (not (isolated ?n)))))
  (:derived (joined ?a ?b - node) (or (reach ?a ?b) (reach ?b ?a)))
  (:action flip :parameters (?n - node) :precondition (on ?n) :effect (not (on ?n))))
"""


def _task(n: int, seed: int) -> tuple[Domain, Problem]:
    rng = random.Random(seed)
    nodes = ["hub"] + [f"n{i}" for i in range(n)]
    edges = [(a, b) for a, b in itertools.permutations(nodes, 2) if rng.random() < 0.25]
    on = [x for x in nodes if rng.random() < 0.7]
    init = " ".join([f"(edge {a} {b})" for a, b in edges] + [f"(on {x})" for x in on])
    problem = (f"(define (problem g) (:domain graph) (:objects {' '.join(nodes[1:])} - node) (:init {init}) "
               "(:goal (covered)))")
    d, _ = load_text(DOMAIN)
    p, _ = load_text(problem)
    assert isinstance(d, Domain) and isinstance(p, Problem)
    return d, p


def _naive(world: World, basic: frozenset[tuple[str, ...]]) -> frozenset[tuple[str, ...]]:
    """The definition: per stratum, add every head whose body holds, until nothing changes."""
    level, _ = strata(world.domain.derived)
    true = set(basic)
    for k in range(max(level.values()) + 1):
        rules = [r for r in world.domain.derived if level[r.pred] == k]
        changed = True
        while changed:
            changed = False
            state = State(frozenset(true), {})
            for r in rules:
                for b in world.bindings(r.params, {}):
                    head = (r.pred, *(b[p.name] for p in r.params))
                    if head not in true and world.holds(r.body, state, b):
                        true.add(head)
                        changed = True
    return frozenset(true)


@pytest.mark.parametrize("seed", range(6))
def test_fixpoint_equals_the_naive_definition(seed: int) -> None:
    d, p = _task(5 + seed, seed)
    world = World(d, p)
    basic = frozenset((f.pred, *f.args) for f in p.init if isinstance(f, Atom))
    assert Deriver(world).closure(basic) == _naive(world, basic)


def test_states_carry_their_derived_atoms_after_each_step() -> None:
    d, p = _task(6, 42)
    world = World(d, p)
    state = world.initial_state()
    for node in sorted({a[1] for a in state.atoms if a[0] == "on"}):
        state = world.apply(world.actions["flip"], {"?n": node}, state)
        basic = frozenset(a for a in state.atoms if a[0] not in world.derived)
        assert state.atoms == _naive(world, basic)


def test_negation_through_a_cycle_is_not_stratified() -> None:
    text = DOMAIN.replace("(:derived (covered)", "(:derived (isolated ?n - node) (not (joined ?n ?n)))\n  (:derived (covered)")
    text = text.replace("(:derived (joined ?a ?b - node) (or (reach ?a ?b) (reach ?b ?a)))",
                        "(:derived (joined ?a ?b - node) (or (reach ?a ?b) (isolated ?b)))")
    d, _ = load_text(text)
    assert isinstance(d, Domain)
    _, cyclic = strata(d.derived)
    assert cyclic is not None
    with pytest.raises(UnsupportedFeature, match="own negation"):
        p, _ = load_text("(define (problem g) (:domain graph) (:objects a - node) (:init) (:goal (covered)))")
        assert isinstance(p, Problem)
        Deriver(World(d, p))


def test_psr_like_fixture_plans_with_derived_goals(tmp_path: object) -> None:
    from pathlib import Path

    from planner.solve import plan

    folder = Path(__file__).parent / "fixtures" / "classes" / "derived"
    d, p = load_task(folder / "domain.pddl", folder / "problem.pddl")
    res = plan(d, p, timeout=30)
    assert res.status == "solved" and res.validation is not None and res.validation.valid
