"""Replanning's pieces without the simulator: states from poses, the new problem, the constraints
that still apply, and the check of what was executed."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from domains.catalogue import load_catalogue
from domains.se3 import rot_z_T, trans
from domains.skills import read_skill_script
from executor.audit import audit
from executor.observe import Observation, Observer, in_view
from executor.replan import (
    dynamic,
    observed_atoms,
    problem_for,
    remaining_constraints,
    static_atoms,
)
from planner.load import load_task
from planner.plans import parse_plan
from planner.reader import load_text
from planner.solve import plan as solve

ROOT = Path(__file__).resolve().parents[2]
DOMAIN = ROOT / "domains/assembly/domain.pddl"
PROBLEM = ROOT / "domains/assembly/problems/paper-two-arms.pddl"
SCRIPT = ROOT / "domains/assembly/scenarios/paper.json"


@pytest.fixture(scope="module")
def task():
    return load_task(DOMAIN, PROBLEM)


@pytest.fixture(scope="module")
def observer():
    script = read_skill_script(SCRIPT)
    return Observer(load_catalogue(), script, script.objects)


def _state(script, k):
    return np.asarray(script.steps[k].state.matrix, dtype=float)


def test_states_accumulate_along_the_script_and_part_way_counts_as_the_earlier_state(observer):
    script = read_skill_script(SCRIPT)
    board = trans(0.65, 0.0, -0.13) @ rot_z_T(0.1)
    loose = trans(0.6, 0.2, -0.15)
    poses = {"baseboard": board, "bolt": board @ _state(script, 2), "nut": loose, "screw": loose @ trans(0.1, 0, 0)}
    states, _ = observer.states(poses, {}, truth=False)
    assert states["bolt"] == ("inserted", "hammered-in", "wrenched-to-angle")
    assert states["nut"] == () and states["screw"] == ()
    # half-way down under the hammer: inserted, not yet hammered in
    half = _state(script, 0).copy()
    half[2, 3] = 0.5 * (_state(script, 0)[2, 3] + _state(script, 1)[2, 3])
    states, _ = observer.states({**poses, "bolt": board @ half}, {}, truth=False)
    assert states["bolt"] == ("inserted",)
    # 2.5 mm off S1: not reached at the robot's check (2 mm), still reached once believed (3 mm)
    off = trans(0.0025, 0.0, 0.0) @ _state(script, 0)
    assert observer.states({**poses, "bolt": board @ off}, {}, truth=False)[0]["bolt"] == ()
    assert observer.states({**poses, "bolt": board @ off}, {"bolt": ("inserted",)}, truth=False)[0]["bolt"] == (
        "inserted",)
    # a part without its reference in view has no state
    assert observer.states({"bolt": board @ _state(script, 0)}, {}, truth=False)[0]["bolt"] == ()


def test_the_camera_sees_the_workcell_only():
    assert in_view(trans(0.65, 0.0, -0.15)) and not in_view(trans(3.0, 3.0, 0.0))


def _obs(states, *, unseen=(), mounted=None):
    poses = {o: np.eye(4) for o in ("baseboard", "bolt", "nut", "screw", "hammer", "wrench", "screwdriver")
             if o not in unseen}
    return Observation(poses, tuple(unseen), mounted or {}, states)


def test_observed_facts_in_the_problems_names(task):
    _, problem = task
    obs = _obs({"bolt": ("inserted",)}, unseen=("screw",), mounted={"right": "hammer"})
    atoms = observed_atoms(obs, problem, {"left-gripper": ("bolt", "cp1"), "third-gripper": ("bolt",)})
    assert ("part-state", "bolt", "inserted") in atoms
    assert ("tool-mounted", "hammer", "right-gripper") in atoms and ("gripper-has-tool", "right-gripper") in atoms
    assert ("tool-at", "hammer", "workstation") not in atoms and ("tool-at", "wrench", "workstation") in atoms
    assert ("part-at", "screw", "workstation") not in atoms and ("part-at", "nut", "workstation") in atoms
    assert ("gripper-can-reach", "left-gripper", "cp1") in atoms
    assert not any(a[1] == "third-gripper" for a in atoms)  # not an object of the problem


def _belief(problem, obs, reach=None):
    reach = reach if reach is not None else {"left-gripper": ("baseboard", "bolt", "nut", "screw", "cp1", "cp2",
                                                                "cp3", "cp4", "cp5", "cp6")}
    return static_atoms(problem) | observed_atoms(obs, problem, reach)


def test_a_decided_ordering_is_dropped_an_undone_one_kept_a_broken_one_reported(task):
    domain, problem = task
    s0 = _belief(problem, _obs({}))
    s1 = _belief(problem, _obs({"bolt": ("inserted",)}))
    s2 = _belief(problem, _obs({"bolt": ("inserted", "hammered-in")}))
    pulled = _belief(problem, _obs({}))
    kept, verdicts = remaining_constraints(domain, problem, [s0, s1, s2])
    texts = {v.text: v.verdict for v in verdicts}
    assert texts["(sometime-before (part-state bolt hammered-in) (part-state bolt inserted))"] == "satisfied"
    assert "hammered-in) (part-state bolt inserted)" not in str(kept)
    # the bolt pulled out: hammering it again must follow inserting it again
    kept, verdicts = remaining_constraints(domain, problem, [s0, s1, s2, pulled])
    assert all(v.verdict == "open" for v in verdicts)
    assert len(kept.args) == 5
    # hammered in without ever being inserted: the ordering is broken, and said so
    jumped = _belief(problem, _obs({"bolt": ("hammered-in",)}))
    _, verdicts = remaining_constraints(domain, problem, [s0, jumped])
    assert {v.text: v.verdict for v in verdicts}[
        "(sometime-before (part-state bolt hammered-in) (part-state bolt inserted))"] == "violated"


def test_the_new_problem_reads_back_and_plans_from_the_observed_state(task):
    from planner.writer import write_problem

    domain, problem = task
    history = [_belief(problem, _obs({"bolt": ("inserted", "hammered-in", "wrenched-to-angle")},
                                     mounted={"left": "wrench"}))]
    new, _ = problem_for(domain, problem, history, name="again")
    parsed, errors = load_text(write_problem(new), file="again.pddl")
    assert not errors and parsed.name == "again"
    result = solve(domain, new, timeout=60.0)
    assert result.plan is not None
    names = [str(s) for s in result.plan.steps]
    assert names[0] == "(unmount-tool wrench left-gripper workstation)"  # aligning needs a free gripper
    assert not any("bolt" in n for n in names)  # what is observed done is not done again
    assert any(n.startswith("(aligning nut cp3") for n in names)


def test_no_reach_of_a_missing_part_means_no_plan_and_explain_names_it(task):
    from planner.explain import explain

    domain, problem = task
    reach = {"left-gripper": ("baseboard", "bolt", "nut", "cp1", "cp2", "cp3", "cp4", "cp5", "cp6")}
    new, _ = problem_for(domain, problem, [_belief(problem, _obs({}, unseen=("screw",)), reach)])
    assert solve(domain, new, timeout=60.0).plan is None
    why = explain(domain, new, timeout=60.0)
    assert any("screw" in r.text for r in why.unreachable)


def test_the_audit_checks_what_ran_over_the_observed_states(task):
    domain, problem = task
    s = [_belief(problem, _obs({}))]
    s.append(_belief(problem, _obs({"bolt": ("inserted",)})))
    s.append(_belief(problem, _obs({"bolt": ("inserted",)}, mounted={"left": "hammer"})))
    s.append(_belief(problem, _obs({"bolt": ("inserted", "hammered-in")}, mounted={"left": "hammer"})))
    steps = parse_plan("(inserting bolt baseboard left-gripper)\n(mount-tool hammer left-gripper workstation)\n"
                       "(hammering bolt baseboard hammer left-gripper)").steps
    a = audit(domain, problem, steps, s)
    assert a.preconditions == () and all(v.holds for v in a.constraints) and not a.goal and not a.valid
    assert a.lines() == ["the goal does not hold in the last observed state"]
    # hammering a bolt observed hammered in before it was ever observed inserted breaks the ordering
    jump = [s[0], _belief(problem, _obs({}, mounted={"left": "hammer"})),
            _belief(problem, _obs({"bolt": ("hammered-in",)}, mounted={"left": "hammer"}))]
    b = audit(domain, problem, parse_plan("(mount-tool hammer left-gripper workstation)\n"
                                          "(hammering bolt baseboard hammer left-gripper)").steps, jump)
    broken = [v for v in b.constraints if not v.holds]
    assert broken and broken[0].state == 2 and "hammered-in" in broken[0].constraint
    # a step run where its precondition did not hold is named
    c = audit(domain, problem, parse_plan("(hammering bolt baseboard hammer left-gripper)").steps, s[:2])
    assert c.preconditions and "tool-mounted hammer left-gripper" in c.preconditions[0]


def test_dynamic_facts_are_the_observed_predicates(task):
    _, problem = task
    atoms = _belief(problem, _obs({"bolt": ("inserted",)}))
    assert {a[0] for a in dynamic(atoms)} <= {"part-at", "tool-at", "part-state", "gripper-can-reach"}
    assert ("mates", "bolt", "baseboard") in atoms - dynamic(atoms)


class _Tracker:
    """Markers of the fake cell: ``hidden`` objects show no marker to the camera."""

    def __init__(self, poses, hidden):
        self.poses, self.hidden = poses, hidden
        self.noise = type("N", (), {"looks": 1})()

    def observe(self, oid, looks=None):
        from executor.sim.markers import PerceptionLost

        if oid in self.hidden:
            raise PerceptionLost(f"no marker of {oid} is visible")
        return self.poses[oid]


class _Driver:
    def __init__(self, T):
        self.T = T

    def gripper_pose(self):
        return self.T


def _cell(poses, hidden, grip):
    world = type("W", (), {"objects": dict.fromkeys(poses), "fixed": ()})()
    return type("C", (), {"tracker": _Tracker(poses, hidden), "world": world,
                          "drivers": {"left": _Driver(grip), "right": _Driver(trans(0.6, -0.6, 0.3))}})()


def test_a_held_tool_whose_markers_face_away_stays_mounted_one_seen_elsewhere_does_not():
    script = read_skill_script(SCRIPT)
    obs = Observer(load_catalogue(), script, ["baseboard", "hammer", "wrench"])
    grip = trans(0.6, 0.3, 0.2)
    poses = {"baseboard": trans(0.65, 0.0, -0.13), "hammer": grip @ trans(0.0, 0.0, 0.03),
             "wrench": trans(0.5, 0.3, -0.15)}
    seen = obs.observe(_cell(poses, (), grip))
    assert seen.mounted == {"left": "hammer"} and seen.unseen == ()
    hidden = _cell(poses, ("hammer",), grip)
    assert obs.observe(hidden).unseen == ("hammer",) and obs.observe(hidden).mounted == {}
    kept = obs.observe(hidden, held={"left": "hammer"})
    assert kept.mounted == {"left": "hammer"} and kept.unseen == ()
    # a tool believed held but seen on the table fell off: it is not mounted
    fell = obs.observe(_cell({**poses, "hammer": trans(0.5, 0.1, -0.15)}, (), grip), held={"left": "hammer"})
    assert fell.mounted == {} and "hammer" in fell.poses


def test_an_object_whose_markers_turn_away_is_believed_where_it_was_last_seen():
    script = read_skill_script(SCRIPT)
    obs = Observer(load_catalogue(), script, ["baseboard", "screwdriver"])
    poses = {"baseboard": trans(0.65, 0.0, -0.13), "screwdriver": trans(0.58, -0.35, -0.15)}
    grip = trans(0.6, 0.3, 0.2)
    first = obs.observe(_cell(poses, (), grip))
    hidden = obs.observe(_cell(poses, ("screwdriver",), grip), last=first.poses)
    assert hidden.unseen == () and np.allclose(hidden.poses["screwdriver"], first.poses["screwdriver"])
    # seen outside the workcell: it left, whatever was seen before
    gone = obs.observe(_cell({**poses, "screwdriver": trans(3.0, 3.0, 0.0)}, (), grip), last=first.poses)
    assert gone.unseen == ("screwdriver",)


def test_a_tool_at_a_gripper_parked_outside_the_workcell_is_mounted_not_missing():
    script = read_skill_script(SCRIPT)
    obs = Observer(load_catalogue(), script, ["baseboard", "hammer"])
    grip = trans(0.3, 0.9, 0.4)  # the idle arm parked beyond the camera's view
    poses = {"baseboard": trans(0.65, 0.0, -0.13), "hammer": grip @ trans(0.0, 0.0, 0.03)}
    seen = obs.observe(_cell(poses, (), grip))
    assert seen.mounted == {"left": "hammer"} and seen.unseen == ()


def test_a_turn_that_ends_short_leaves_the_state_before_it(observer):
    """A bolt wrenched to a few degrees short of S3 is still hammered in (and inserted): the turn's
    angle decides only the wrenched state, so the earlier states do not vanish with it."""
    script = read_skill_script(SCRIPT)
    board = trans(0.65, 0.0, -0.13) @ rot_z_T(0.1)
    loose = trans(0.6, 0.2, -0.15)
    short = _state(script, 2) @ rot_z_T(np.deg2rad(4.0))
    poses = {"baseboard": board, "bolt": board @ short, "nut": loose, "screw": loose @ trans(0.1, 0, 0)}
    assert observer.states(poses, {}, truth=False)[0]["bolt"] == ("inserted", "hammered-in")
    assert observer.states(poses, {}, truth=True)[0]["bolt"] == ("inserted", "hammered-in")
    # off the hammered position (3.5 mm aside): none of them
    aside = trans(0.0035, 0.0, 0.0) @ short
    assert observer.states({**poses, "bolt": board @ aside}, {}, truth=False)[0]["bolt"] == ()
