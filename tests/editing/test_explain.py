"""`pad explain` on unsolvable variants made here from the assembly domain and the IPC corpus.

Each variant removes something from an original problem (an object with its facts, a fact)
or adds a conflicting constraint; the explanation must name exactly the goal conditions that
became unreachable, and the originals must come out solvable.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
from typer.testing import CliRunner

from domains.problem import build_problem
from domains.skills import read_skill_script
from pad.cli import app
from planner.compile import conjoin
from planner.explain import Explanation, explain
from planner.load import load_task
from planner.model import And, Atom, NumericFact, Problem
from planner.reader import load_text
from planner.writer import write_problem

REPO = Path(__file__).resolve().parents[2]
ASSEMBLY = REPO / "domains" / "assembly" / "domain.pddl"


# ---------------------------------------------------------------- variant makers
def _problem(text: str) -> Problem:
    model, errors = load_text(text)
    assert not errors and isinstance(model, Problem)
    return model


def drop_objects(text: str, names: set[str]) -> str:
    """The problem without the named objects and every initial fact that mentions them."""
    p = _problem(text)
    init = tuple(f for f in p.init if not set(f.args if isinstance(f, Atom) else f.fluent.args) & names)
    return write_problem(dataclasses.replace(p, objects=tuple(o for o in p.objects if o.name not in names),
                                             init=init))


def drop_facts(text: str, pred: str, args: tuple[str, ...] | None = None) -> str:
    """The problem without the initial facts of ``pred`` (only ``args`` when given)."""
    p = _problem(text)
    init = tuple(f for f in p.init if not (isinstance(f, Atom) and f.pred == pred and args in (None, f.args)))
    return write_problem(dataclasses.replace(p, init=init))


def add_goal(text: str, atom: str) -> str:
    """The problem with one more goal atom."""
    p = _problem(text)
    extra = _problem(f"(define (problem x) (:domain d) (:goal {atom}))").goal
    assert extra is not None
    return write_problem(dataclasses.replace(p, goal=conjoin([g for g in (p.goal, extra) if g is not None])))


def add_constraints(text: str, formula: str) -> str:
    """The problem with more hard constraints."""
    p = _problem(text)
    extra = _problem(f"(define (problem x) (:domain d) (:constraints {formula}))").constraints
    assert extra is not None
    return write_problem(dataclasses.replace(p, constraints=conjoin([c for c in (p.constraints, extra) if c])))


def run(domain: Path, problem_text: str, tmp_path: Path, name: str = "variant.pddl") -> tuple[Explanation, Path]:
    path = tmp_path / name
    path.write_text(problem_text, encoding="utf-8")
    d, p = load_task(domain, path)
    return explain(d, p, timeout=120), path


def named(e: Explanation) -> set[str]:
    return {r.text for r in e.unreachable}


def assembly_problem() -> str:
    return build_problem(read_skill_script(REPO / "domains" / "assembly" / "scenarios" / "paper.json"),
                         name="generated")


# ---------------------------------------------------------------- assembly (always runs)
def test_assembly_without_the_hammer(tmp_path: Path) -> None:
    e, path = run(ASSEMBLY, drop_objects(assembly_problem(), {"hammer"}), tmp_path)
    assert e.status == "unsolvable"
    assert named(e) == {"(part-state bolt hammered-in)"}
    chain = "\n".join(e.lines())
    assert "(hammering bolt ?r ?t ?g) needs" in chain
    assert "(tool-for ?t can-hammer) has no fact in :init" in chain
    assert "hammering" in {d.name for d in e.dead_actions}
    # the demonstrated order puts wrenching after hammering: that goal conflicts with the constraint
    assert e.conflict is not None and e.conflict.proven
    assert e.conflict.goals == ("(part-state bolt wrenched-to-angle)",)
    assert e.conflict.constraints == (
        "(sometime-before (part-state bolt wrenched-to-angle) (part-state bolt hammered-in))",)
    result = CliRunner().invoke(app, ["explain", str(ASSEMBLY), str(path), "--json"])
    assert result.exit_code == 1, result.output
    report = json.loads(result.stdout)
    assert [g["condition"] for g in report["unreachable_goals"]] == ["(part-state bolt hammered-in)"]


def test_assembly_original_is_solvable(tmp_path: Path) -> None:
    path = tmp_path / "generated.pddl"
    path.write_text(assembly_problem(), encoding="utf-8")
    result = CliRunner().invoke(app, ["explain", str(ASSEMBLY), str(path)])
    assert result.exit_code == 0, result.output
    assert result.stdout.startswith("solvable: fast-downward found a plan of 11 steps")


def test_goal_that_holds_initially_is_never_named(tmp_path: Path) -> None:
    text = add_goal(drop_objects(assembly_problem(), {"hammer"}), "(part-ready bolt)")
    e, _ = run(ASSEMBLY, text, tmp_path)
    assert named(e) == {"(part-state bolt hammered-in)"}
    assert e.goals == 7


@pytest.mark.slow
def test_assembly_orderings_in_a_cycle(tmp_path: Path) -> None:
    # bolt inserted before hammered-in (demonstrated) and hammered-in before inserted (added)
    text = add_constraints(assembly_problem(),
                           "(sometime-before (part-state bolt inserted) (part-state bolt hammered-in))")
    e, _ = run(ASSEMBLY, text, tmp_path)
    assert e.status == "unsolvable" and not e.unreachable
    assert e.conflict is not None and e.conflict.proven
    assert set(e.conflict.constraints) == {
        "(sometime-before (part-state bolt hammered-in) (part-state bolt inserted))",
        "(sometime-before (part-state bolt inserted) (part-state bolt hammered-in))"}
    assert len(e.conflict.goals) == 1


def test_bad_input_is_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.pddl"
    bad.write_text("(define (problem p) (:domain assembly) (:init (part-at nowhere)) (:goal (and)))\n")
    result = CliRunner().invoke(app, ["explain", str(ASSEMBLY), str(bad)])
    assert result.exit_code == 2
    assert "bad.pddl:1:" in result.output and "Traceback" not in result.output
    result = CliRunner().invoke(app, ["explain", str(ASSEMBLY), str(bad), "--timeout", "0"])
    assert result.exit_code == 2 and "--timeout" in result.output


# ---------------------------------------------------------------- IPC corpus variants
def _ipc(reference_dir: Path, variant: str, problem: str, domain: str = "domain.pddl") -> tuple[Path, str]:
    folder = reference_dir / "pddl" / variant
    if not (folder / problem).is_file():
        pytest.skip(f"{variant} not in the reference data")
    return folder / domain, (folder / problem).read_text(encoding="utf-8")


def test_gripper_without_one_ball_fact(reference_dir: Path, tmp_path: Path) -> None:
    domain, text = _ipc(reference_dir, "ipc/gripper", "prob01.pddl")
    e, _ = run(domain, drop_facts(text, "ball", ("ball1",)), tmp_path)
    assert e.status == "unsolvable"
    assert named(e) == {"(at ball1 roomb)"}
    assert "(ball ball1) is not in :init, and no action adds 'ball'" in "\n".join(e.lines())


def test_blocks_without_handempty(reference_dir: Path, tmp_path: Path) -> None:
    domain, text = _ipc(reference_dir, "classical/blocks", "probBLOCKS-4-0.pddl")
    text = add_goal(drop_facts(text, "handempty"), "(ontable a)")  # holds initially: never named
    e, _ = run(domain, text, tmp_path)
    assert named(e) == {"(on d c)", "(on c b)", "(on b a)"}
    assert {d.name for d in e.dead_actions} == {"pick-up", "put-down", "stack", "unstack"}


def test_elevators_without_the_slow_elevators(reference_dir: Path, tmp_path: Path) -> None:
    domain, text = _ipc(reference_dir, "ipc/elevators-sat08-strips", "p01.pddl")
    p = _problem(text)
    slow = {o.name for o in p.objects if o.types == ("slow-elevator",)}
    e, _ = run(domain, drop_objects(text, slow), tmp_path)
    # the fast elevators stop at even floors only: p0 (n3), p1 (to n5), p2 (n7) cannot travel, p3 can
    assert named(e) == {"(passenger-at p0 n4)", "(passenger-at p1 n5)", "(passenger-at p2 n6)"}
    assert {d.name for d in e.dead_actions} == {"move-up-slow", "move-down-slow"}
    assert "there is no object of type 'slow-elevator'" in "\n".join(e.lines())


def test_pddl3_trucks_with_orderings_both_ways(reference_dir: Path, tmp_path: Path) -> None:
    domain, text = _ipc(reference_dir, "pddl3/trucks-preferences-qualitative", "instances/instance-1.pddl")
    order = "(sometime-before (delivered package1 l3 t3) (at-destination package2 l1))"
    back = "(sometime-before (at-destination package2 l1) (delivered package1 l3 t3))"
    e, _ = run(domain, add_constraints(text, f"(and {order} {back})"), tmp_path)
    assert e.status == "unsolvable" and not e.unreachable  # each goal alone is reachable
    assert e.conflict is not None and e.conflict.proven
    assert e.conflict.goals == ("(at-destination package2 l1)",)
    assert set(e.conflict.constraints) == {order, back}


ORIGINALS = [("ipc/gripper", "prob01.pddl"), ("classical/blocks", "probBLOCKS-4-0.pddl"),
             ("ipc/elevators-sat08-strips", "p01.pddl"),
             ("pddl3/trucks-preferences-qualitative", "instances/instance-1.pddl")]


@pytest.mark.parametrize(("variant", "problem"), ORIGINALS)
def test_originals_are_solvable(reference_dir: Path, tmp_path: Path, variant: str, problem: str) -> None:
    domain, text = _ipc(reference_dir, variant, problem)
    e, _ = run(domain, text, tmp_path)
    assert e.status == "solvable" and e.plan_length and e.plan_length > 0
    assert e.lines()[0].startswith("solvable: ")


@pytest.mark.slow
@pytest.mark.parametrize("case", ["assembly", "gripper", "blocks", "elevators"])
def test_named_goals_are_exactly_the_ones_no_plan_reaches(reference_dir: Path, tmp_path: Path, case: str) -> None:
    """The oracle is the planner itself: each goal alone, without constraints."""
    from planner.solve import plan

    if case == "assembly":
        domain, text = ASSEMBLY, drop_objects(assembly_problem(), {"hammer"})
    elif case == "gripper":
        domain, text = _ipc(reference_dir, "ipc/gripper", "prob01.pddl")
        text = drop_facts(text, "ball", ("ball1",))
    elif case == "blocks":
        domain, text = _ipc(reference_dir, "classical/blocks", "probBLOCKS-4-0.pddl")
        text = drop_facts(text, "handempty")
    else:
        domain, text = _ipc(reference_dir, "ipc/elevators-sat08-strips", "p01.pddl")
        slow = {o.name for o in _problem(text).objects if o.types == ("slow-elevator",)}
        text = drop_objects(text, slow)
    e, path = run(domain, text, tmp_path)
    d, p = load_task(domain, path)
    goals = p.goal.args if isinstance(p.goal, And) else (p.goal,)
    for g in goals:
        assert isinstance(g, Atom)
        single = dataclasses.replace(p, goal=g, constraints=None)
        status = plan(d, single, timeout=60, optimise=False).status
        shown = "(" + " ".join((g.pred, *g.args)) + ")"
        assert (status == "unsolvable") == (shown in named(e)), (shown, status)


def test_numeric_facts_survive_the_variant_maker() -> None:
    text = "(define (problem p) (:domain d) (:objects a b) (:init (= (f a) 1) (= (f b) 2)) (:goal (and)))"
    out = drop_objects(text, {"a"})
    p = _problem(out)
    assert [f.fluent.args for f in p.init if isinstance(f, NumericFact)] == [("b",)]


def test_pad_plan_points_to_pad_explain(tmp_path: Path) -> None:
    path = tmp_path / "no-hammer.pddl"
    path.write_text(drop_objects(assembly_problem(), {"hammer"}), encoding="utf-8")
    result = CliRunner().invoke(app, ["plan", str(ASSEMBLY), str(path), "--timeout", "60"])
    assert result.exit_code == 1
    assert f"why: pad explain {ASSEMBLY} {path}" in result.output


def test_a_constraint_alone_is_a_minimal_conflict(reference_dir: Path, tmp_path: Path) -> None:
    # the robot starts in rooma: the constraint alone has no plan, whatever the goals
    domain, text = _ipc(reference_dir, "ipc/gripper", "prob01.pddl")
    e, _ = run(domain, add_constraints(text, "(always (at-robby roomb))"), tmp_path)
    assert e.status == "unsolvable"
    assert e.conflict is not None and e.conflict.proven
    assert e.conflict.goals == () and e.conflict.constraints == ("(always (at-robby roomb))",)
