"""planner.solve: engines, constraint compilation, statuses, mapping plans back."""

from __future__ import annotations

from pathlib import Path

import pytest

from domains.errors import InputError, UnsupportedFeature
from planner.load import load_task
from planner.reader import load_text
from planner.solve import avoid_name_clashes, plan
from planner.status import Search, Status

MINI = Path(__file__).parent / "fixtures" / "mini"

CLASH_DOMAIN = """(define (domain clash)
  (:requirements :strips :typing :negative-preconditions :constraints)
  (:types tool part)
  (:predicates (done ?p - part) (used ?t - tool) (ready ?t - tool))
  (:action hammer :parameters (?t - tool ?p - part)
    :precondition (not (done ?p)) :effect (and (done ?p) (used ?t))))"""
CLASH_PROBLEM = """(define (problem c1) (:domain clash)
  (:objects hammer - tool screw bolt - part)
  (:init)
  (:goal (and (done screw) (done bolt)))
  (:constraints (sometime-before (done screw) (done bolt))))"""


def _task(dom: str, prob: str):  # type: ignore[no-untyped-def]
    d, e1 = load_text(dom, file="d.pddl")
    p, e2 = load_text(prob, file="p.pddl")
    assert not e1 and not e2
    return d, p


def _paper(repo_root: Path):  # type: ignore[no-untyped-def]
    prob = repo_root / "domains/assembly/problems/paper.pddl"
    if not prob.exists():
        pytest.skip("paper problem not in the repo yet")
    return load_task(repo_root / "domains/assembly/domain.pddl", prob)


@pytest.mark.parametrize("engine", ["fast-downward", "pyperplan"])
def test_solves_paper_in_demonstrated_order(repo_root: Path, engine: str) -> None:
    d, p = _paper(repo_root)
    res = plan(d, p, planner=engine, timeout=60)
    assert res.status == "solved" and res.validation is not None and res.validation.valid
    names = [(s.name, s.args[0]) for s in res.plan.steps]  # type: ignore[union-attr]
    order = [names.index(x) for x in [("inserting", "bolt"), ("hammering", "bolt"), ("wrenching", "bolt"),
                                      ("aligning", "nut"), ("inserting", "screw"), ("screwing", "screw")]]
    assert order == sorted(order)


@pytest.mark.parametrize("engine", ["fast-downward", "pyperplan"])
def test_object_named_like_action_and_predicate_is_planned(engine: str) -> None:
    d, p = _task(CLASH_DOMAIN, CLASH_PROBLEM)
    res = plan(d, p, planner=engine, timeout=30)
    assert res.status == "solved"
    assert [s.args for s in res.plan.steps] == [("hammer", "bolt"), ("hammer", "screw")]  # type: ignore[union-attr]


def test_renaming_for_unified_planning_maps_back() -> None:
    d, p = _task(CLASH_DOMAIN, CLASH_PROBLEM)
    d2, p2, back = avoid_name_clashes(d, p)
    assert back == {"hammer-obj": "hammer"}
    assert [o.name for o in p2.objects] == ["hammer-obj", "screw", "bolt"]
    from unified_planning.io import PDDLReader

    from planner.writer import write_domain, write_problem

    problem = PDDLReader().parse_problem_string(write_domain(d2), write_problem(p2))
    assert problem.object("hammer-obj") is not None


def test_constraint_without_monitor_goes_through_unified_planning() -> None:
    prob = CLASH_PROBLEM.replace("(sometime-before (done screw) (done bolt))", "(sometime (used hammer))")
    d, p = _task(CLASH_DOMAIN, prob)
    res = plan(d, p, planner="fast-downward", timeout=60)
    assert res.status == "solved" and "TrajectoryConstraintsRemover" in res.compilation


def test_unsatisfiable_ordering_is_unsolvable_not_an_error() -> None:
    prob = CLASH_PROBLEM.replace(
        "(sometime-before (done screw) (done bolt))",
        "(and (sometime-before (done screw) (done bolt)) (sometime-before (done bolt) (done screw)))",
    )
    d, p = _task(CLASH_DOMAIN, prob)
    assert plan(d, p, planner="fast-downward", timeout=30).status == "unsolvable"


def test_reports_violated_preferences_of_plan(tmp_path: Path) -> None:
    text = (MINI / "problem.pddl").read_text()
    start = text.index("(always")
    end = text.index("(forall (?x")
    (tmp_path / "p.pddl").write_text(text[:start] + text[end:])
    d, p = load_task(MINI / "domain.pddl", tmp_path / "p.pddl")
    res = plan(d, p, planner="fast-downward", timeout=30)
    assert res.status == "solved" and res.validation is not None
    assert "light" in res.validation.violated  # c (heavy) must be picked to free a


def test_optimising_preferences_lowers_the_metric(tmp_path: Path) -> None:
    text = (MINI / "problem.pddl").read_text()
    (tmp_path / "p.pddl").write_text(text[: text.index("(always")] + text[text.index("(forall (?x"):])
    d, p = load_task(MINI / "domain.pddl", tmp_path / "p.pddl")
    plain = plan(d, p, planner="fast-downward", timeout=60, optimise=False)
    better = plan(d, p, planner="fast-downward", timeout=60, optimise=True)
    assert plain.validation is not None and better.validation is not None
    assert better.validation.valid
    assert better.validation.metric is not None and plain.validation.metric is not None
    assert better.validation.metric < plain.validation.metric
    assert "painted-a" not in better.validation.violated  # reachable: mount the brush, paint, stack


def test_pyperplan_refuses_universal_preconditions_with_hint() -> None:
    d, p = load_task(MINI / "domain.pddl", MINI / "problem.pddl")
    with pytest.raises(UnsupportedFeature):
        plan(d, p, planner="pyperplan", timeout=30)


def test_unknown_planner_lists_known_ones() -> None:
    d, p = _task(CLASH_DOMAIN, CLASH_PROBLEM)
    with pytest.raises(InputError, match="known: fast-downward, pyperplan"):
        plan(d, p, planner="fdd")


def test_total_cost_metric_with_optimal_gets_the_cheapest_plan() -> None:
    folder = Path(__file__).parent / "fixtures" / "costs"
    d, p = load_task(folder / "domain.pddl", folder / "problem.pddl")
    res = plan(d, p, planner="fast-downward", timeout=60, mode=Search.OPTIMAL)
    assert res.status is Status.SOLVED and res.cost == 16  # via 'far' (2 + 3 + 1 + 10), not 10 + 1 + 10


def test_first_plan_with_costs_returns_at_once() -> None:
    """Without --optimal the first plan (LAMA's first iteration) comes back, long before the time-out."""
    folder = Path(__file__).parent / "fixtures" / "costs"
    d, p = load_task(folder / "domain.pddl", folder / "problem.pddl")
    res = plan(d, p, planner="fast-downward", timeout=60)
    assert res.status is Status.SOLVED and res.time_s < 30 and res.cost is not None and res.cost >= 16


def test_anytime_returns_a_valid_plan_no_worse_than_the_first() -> None:
    folder = Path(__file__).parent / "fixtures" / "costs"
    d, p = load_task(folder / "domain.pddl", folder / "problem.pddl")
    first = plan(d, p, planner="fast-downward", timeout=60)
    best = plan(d, p, planner="fast-downward", timeout=3, mode=Search.ANYTIME)
    assert best.status is Status.SOLVED and best.validation is not None and best.validation.valid
    assert first.cost is not None and best.cost is not None and best.cost <= first.cost


def test_missing_engine_says_how_to_install(monkeypatch: pytest.MonkeyPatch) -> None:
    from domains.errors import BackendMissing
    from planner import fast_downward

    monkeypatch.setattr(fast_downward, "downward_dir", lambda: None)
    d, p = _task(CLASH_DOMAIN, CLASH_PROBLEM)
    with pytest.raises(BackendMissing, match="pip install up-fast-downward"):
        plan(d, p, planner="fast-downward")


def test_timeout_is_a_status() -> None:
    d, p = _task(CLASH_DOMAIN, CLASH_PROBLEM)
    assert plan(d, p, planner="fast-downward", timeout=0.01).status is Status.TIMEOUT


TRIVIAL_DOMAIN = """(define (domain trivial)
  (:requirements :strips :constraints :action-costs)
  (:predicates (a) (b))
  (:functions (total-cost) - number)
  (:action mk-a :parameters () :precondition () :effect (and (a) (increase (total-cost) 1)))
  (:action mk-b :parameters () :precondition (a) :effect (and (b) (increase (total-cost) 1))))"""
STRIPS_DOMAIN = """(define (domain trivial)
  (:requirements :strips :constraints)
  (:predicates (a) (b))
  (:action mk-a :parameters () :precondition () :effect (a))
  (:action mk-b :parameters () :precondition (a) :effect (b)))"""


@pytest.mark.parametrize("engine", ["fast-downward", "pyperplan"])
@pytest.mark.parametrize("goal", ["(and)", "(and (a))", "(a)"])
def test_goal_true_initially_is_solved_by_the_empty_plan(engine: str, goal: str) -> None:
    # with costs the problem leaves total-cost out of :init (IPC settlers): it starts at 0
    costs = engine == "fast-downward"
    d, p = _task(TRIVIAL_DOMAIN if costs else STRIPS_DOMAIN,
                 f"(define (problem t) (:domain trivial) (:init (a)) (:goal {goal})"
                 + (" (:metric minimize (total-cost)))" if costs else ")"))
    for mode in Search:
        res = plan(d, p, planner=engine, timeout=30, mode=mode)
        assert res.status is Status.SOLVED and res.plan is not None and res.plan.steps == ()
        assert res.validation is not None and res.validation.valid and res.cost == 0


@pytest.mark.parametrize("engine", ["fast-downward", "pyperplan"])
def test_empty_goal_with_a_hard_constraint_still_plans(engine: str) -> None:
    d, p = _task(STRIPS_DOMAIN, "(define (problem t) (:domain trivial) (:init) (:goal (and)) "
                                 "(:constraints (at end (b))))")
    res = plan(d, p, planner=engine, timeout=60)
    assert res.status is Status.SOLVED and [s.name for s in res.plan.steps] == ["mk-a", "mk-b"]  # type: ignore[union-attr]


def test_strips_engine_takes_an_action_without_precondition() -> None:
    d, p = _task(STRIPS_DOMAIN, "(define (problem t) (:domain trivial) (:init) (:goal (b)))")
    res = plan(d, p, planner="pyperplan", timeout=30)
    assert res.status is Status.SOLVED and [s.name for s in res.plan.steps] == ["mk-a", "mk-b"]  # type: ignore[union-attr]
