"""planner.pddl_bridge: the compiled STRIPS task in the `pddl` package's model."""

from __future__ import annotations

from pathlib import Path

import pytest

from domains.errors import UnsupportedFeature
from planner.compile import compile_constraints, strip_preferences
from planner.joins import compile_static_joins
from planner.load import load_task
from planner.pddl_bridge import to_pddl_package, write_strips
from planner.reader import load_text
from planner.strips import compile_disjunctions, compile_negative_preconditions

MINI = Path(__file__).parent / "fixtures" / "mini"


def test_compiled_paper_task_is_strips_for_the_pddl_package(repo_root: Path) -> None:
    prob = repo_root / "domains/assembly/problems/paper.pddl"
    if not prob.exists():
        pytest.skip("paper problem not in the repo yet")
    d, p = load_task(repo_root / "domains/assembly/domain.pddl", prob)
    c = compile_constraints(*strip_preferences(d, p))
    d2, p2 = compile_negative_preconditions(compile_disjunctions(c.domain), c.problem)
    d2, p2 = compile_static_joins(d2, p2)
    pdomain, _ = to_pddl_package(d2, p2)
    assert {a.name for a in pdomain.actions} == {a.name for a in d2.actions}  # type: ignore[attr-defined]
    domain_text, problem_text = write_strips(d2, p2)
    again, errors = load_text(domain_text)
    assert not errors and {a.name for a in again.actions} == {a.name for a in d2.actions}  # type: ignore[union-attr]
    assert not load_text(problem_text)[1]


def test_refuses_adl_task() -> None:
    d, p = load_task(MINI / "domain.pddl", MINI / "problem.pddl")
    with pytest.raises(UnsupportedFeature):
        to_pddl_package(*strip_preferences(d, p))
