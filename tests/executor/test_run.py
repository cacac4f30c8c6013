"""The executor on the simulated Baxter: repeat until the postcondition, stop on failures."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from domains.catalogue import load_catalogue
from domains.skills import read_skill_script
from executor import teaching
from executor.export import export_npz
from executor.grounding import ground
from executor.motion import Limits
from executor.report import Cause
from executor.run import Executor
from executor.sim.scene import random_setup
from executor.skills.carrying import probe_depth
from executor.tolerances import TOLERANCES
from planner.plans import parse_plan
from robots import baxter

PAPER = Path(__file__).resolve().parents[2] / "domains/assembly/scenarios/paper.json"
HAMMER_PLAN = (
    "(mount-tool hammer left-gripper workstation)\n"
    "(hammering bolt baseboard hammer left-gripper)\n"
    "(unmount-tool hammer left-gripper workstation)"
)


@pytest.fixture(scope="module")
def cat():
    return load_catalogue()


@pytest.fixture(scope="module")
def prims(cat):
    return teaching.train(cat, ["hammering"], n_demos=4, seed=0)


def _executor(cat, prims, seed=0, **kw):
    script = read_skill_script(PAPER)
    rng = np.random.default_rng(seed)
    ex = Executor(
        cat,
        random_setup(cat, ["baseboard", "bolt", "hammer"], rng),
        prims,
        robot=baxter.load(),
        seed=seed,
        **kw,
    )
    assert ex.place("bolt", "baseboard", np.asarray(script.steps[0].state.matrix))  # S1: inserted
    return ex, ground(parse_plan(HAMMER_PLAN), script)


def test_hammering_repeats_until_the_bolt_is_down(cat, prims, tmp_path):
    ex, steps = _executor(cat, prims)
    z0 = (np.linalg.inv(ex.world.pose("baseboard")) @ ex.world.pose("bolt"))[2, 3]
    report = ex.execute(steps)
    assert report.success, report.to_json()
    hammer = report.steps[1]
    assert hammer.action == "hammering" and hammer.attempts >= 1
    assert hammer.error_mm <= TOLERANCES.true_mm and hammer.error_deg <= TOLERANCES.true_deg
    assert report.to_json()["tolerances"] == TOLERANCES.to_json()
    z1 = (np.linalg.inv(ex.world.pose("baseboard")) @ ex.world.pose("bolt"))[2, 3]
    assert z0 - z1 > 0.025  # driven down by the strikes (34 mm when fully home)
    path = export_npz(ex.log, ex.world.robot, tmp_path / "joints.npz")
    data = np.load(path)
    assert data["left"].shape[1] == 7 and np.allclose(np.diff(data["t"]), 0.01)
    assert len(data["t"]) >= int(report.sim_time_s * 100) - 2


def test_excessive_torque_stops_the_step_and_later_steps_do_not_run(cat, prims):
    ex, steps = _executor(cat, prims, limits=Limits(torque_share=0.02, torque_hold=0.01))
    report = ex.execute(steps)
    assert not report.success
    assert (
        report.failure is not None
        and report.failure.cause == Cause.TORQUE
        and report.failure.step == 2
    )
    assert [s.step for s in report.steps] == [1, 2]  # the unmount never ran
    assert report.failure.state is not None and "translation_mm" in report.failure.state
    assert ex.world.engaged == {}  # left consistent


def test_a_step_without_primitive_is_reported_as_such(cat, prims):
    ex, _ = _executor(cat, {})
    script = read_skill_script(PAPER)
    rep = ex.execute(ground(parse_plan("(inserting bolt baseboard left-gripper)"), script))
    assert rep.failure is not None and rep.failure.cause == Cause.NO_PRIMITIVE and rep.steps[0].attempts == 0


def test_insertion_presses_a_screw_through_the_nut_into_its_hole_but_not_a_bolt(cat):
    script = read_skill_script(PAPER)
    setup = random_setup(cat, ["baseboard", "bolt", "nut", "screw"], np.random.default_rng(0))
    ex = Executor(cat, setup, {}, robot=None)
    screw, bolt = (
        ground(parse_plan(plan), script)[0]
        for plan in (
            "(inserting screw cp4 left-gripper)",
            "(inserting bolt baseboard left-gripper)",
        )
    )
    # the screw's goal leaves its tip on top of the nut, 8 mm above the board: pressed 4 mm into the hole
    assert probe_depth(ex.cell, screw, screw.goal) == pytest.approx(0.012, abs=1e-4)
    assert probe_depth(ex.cell, bolt, bolt.goal) == 0.0  # the bolt's goal is deep in its hole already
