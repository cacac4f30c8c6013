"""Motions that meet resistance stop there instead of pressing on to the torque limit."""

from __future__ import annotations

import numpy as np
import pytest

from domains.catalogue import load_catalogue
from domains.se3 import trans
from executor.motion import Limits
from executor.report import Cause
from executor.run import Executor
from executor.sim.scene import random_setup
from robots import baxter


def _press_on_the_board(limits: Limits | None = None):
    """Bring the open gripper down over the baseboard to a grasp centre 10 mm below its top: the
    70 mm fingers land on the board 25 mm before the grasp centre gets there (a pick of a low
    part standing on it)."""
    cat = load_catalogue()
    setup = random_setup(cat, ["baseboard"], np.random.default_rng(0))
    ex = Executor(cat, setup, {}, robot=baxter.load(), limits=limits)
    drv = ex.drivers["left"]
    T = ex.world.pose("baseboard") @ np.asarray(cat.get("baseboard").grasps[0])
    assert drv.move_to(trans(0, 0, 0.08) @ T, 1.5).ok
    return ex, drv, T, drv.move_to(T, 0.8)


def test_a_move_into_a_surface_stops_on_contact_and_stops_pressing():
    ex, drv, T, out = _press_on_the_board()
    assert out.ok and out.contact, out
    assert "stopped on contact" in out.detail and drv.contacts == 1
    # stopped where the finger tips met the board, well above the commanded grasp centre
    assert drv.gripper_pose()[2, 3] - T[2, 3] > 0.015
    held = drv.hold(0.5)
    assert held.ok
    share = np.abs(ex.world.data.actuator_force[drv.act]) / drv.force_limit
    assert share.max() < drv.limits.contact_share  # the arm rests on the board, not pushing into it


def test_without_the_contact_stop_the_same_move_ends_on_the_torque_criterion():
    _, drv, _, out = _press_on_the_board(Limits(contact_share=2.0))
    assert not out.ok and out.cause == Cause.TORQUE, out
    assert drv.contacts == 0


@pytest.mark.parametrize("share", [0.0, -1.0, float("nan")])
def test_limits_refuse_a_contact_share_that_is_not_positive(share):
    with pytest.raises(ValueError, match="contact_share"):
        Limits(contact_share=share)


@pytest.mark.slow
def test_aligning_a_nut_again_picks_it_off_the_board_without_pressing_into_it():
    """The demo's failure: a nut already at S4 on the board is aligned once more (the observed
    check asked for another attempt). With the catalogue's grasp (the finger tips 29 mm into the
    board) and no contact stop, the pick pressed on in this scene until left_w1's torque
    criterion stopped the step; the grasp backed off to the finger tips and the contact stop
    each prevent it."""
    from domains.skills import read_skill_script
    from executor import teaching
    from executor.grounding import ground
    from executor.tolerances import TOLERANCES
    from planner.plans import parse_plan

    from .test_run import PAPER

    cat = load_catalogue()
    script = read_skill_script(PAPER)
    prims = teaching.train(cat, ["aligning"], n_demos=4, seed=0)
    setup = random_setup(cat, ["baseboard", "nut"], np.random.default_rng(0))
    ex = Executor(cat, setup, prims, robot=baxter.load(), seed=0)
    assert ex.place("nut", "baseboard", np.asarray(script.steps[3].state.matrix))  # S4: on the board
    (step,) = ground(parse_plan("(aligning nut cp3 left-gripper)"), script)
    rep = ex.run_step(step)
    assert rep.success and rep.cause is None, rep
    assert rep.error_mm <= TOLERANCES.true_mm and rep.error_deg <= TOLERANCES.true_deg
