"""Assembly physics with a stand-in hand: holes admit aligned parts only, tools engage aligned heads."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from domains.catalogue import load_catalogue
from domains.se3 import inv_T, rot_x_T, rot_z_T, trans
from executor.sim.contacts import AssemblyPhysics, no_contact_pairs
from executor.sim.objects import object_model
from executor.sim.world import World

BOARD = trans(0.5, 0.0, 0.045)  # board model frame: centre of its top face


@pytest.fixture(scope="module")
def cat():
    return load_catalogue()


def _world(cat, ids):
    objs = {i: object_model(cat.get(i)) for i in ids}
    place = {"baseboard": BOARD, "bolt": trans(0.4, 0.15, 0.006), "wrench": trans(0.3, -0.2, 0.0)}
    w = World(
        objs,
        {i: place[i] for i in ids},
        no_contact=no_contact_pairs(objs, [i for i in ids if objs[i].kind == "tool"]),
    )
    return w, AssemblyPhysics(w)


def _drive(w, ph, T_goal, seconds):
    T0 = w.grasp_frame("left")
    n = int(seconds / 0.01)
    for k in range(1, n + 1):
        a = k / n
        T = T_goal.copy()
        T[:3, 3] = (1 - a) * T0[:3, 3] + a * T_goal[:3, 3]
        w.drive_standin("left", T @ inv_T(trans(0, 0, 0.035)))
        for _ in range(5):
            mujoco.mj_step(w.model, w.data)
        ph.update()


def _insert(cat, offset):
    w, ph = _world(cat, ["baseboard", "bolt"])
    G = np.asarray(cat.get("bolt").grasps[0])
    hole = w.socket_pose(0)  # the square bolt hole at x = +43 mm
    start = hole @ trans(offset, 0, 0.08) @ G
    w.reset_standin("left", start @ inv_T(trans(0, 0, 0.035)))
    w.set_object_pose("bolt", start @ inv_T(G))
    w.grasp("left", "bolt")
    _drive(w, ph, hole @ trans(offset, 0, -0.006) @ G, 1.0)  # the goal of S1: tip 6 mm in
    bottom = (inv_T(hole) @ w.pose("bolt"))[2, 3] - 0.006
    w.release("left")
    return w, ph, bottom


def test_aligned_bolt_goes_into_the_hole_and_sits_there(cat):
    w, ph, bottom = _insert(cat, 0.0)
    assert bottom < -0.003  # in the hole (the stand-in hand lags its target a little)
    assert ph.try_seat("bolt") == 0
    z0 = (inv_T(w.socket_pose(0)) @ w.pose("bolt"))[2, 3]
    for _ in range(500):
        mujoco.mj_step(w.model, w.data)
    z = (inv_T(w.socket_pose(0)) @ w.pose("bolt"))[2, 3]
    assert abs(z0) < 0.003  # released near S1 (the stand-in hand lags its target a little)
    assert abs(z - z0) < 1e-4  # friction holds it where it was let go: no drop, no creep


def test_misaligned_bolt_is_stopped_by_the_board(cat):
    _, ph, bottom = _insert(cat, 0.005)  # 5 mm off: the shank (r 5 mm) lands on the board top
    assert bottom > -0.001


def test_wrench_turns_the_bolt_only_when_engaged(cat):
    w, ph = _world(cat, ["baseboard", "bolt", "wrench"])
    w.set_object_pose("bolt", BOARD @ trans(0.043, 0, -0.034))
    assert ph.try_seat("bolt") == 0
    wrench = w.objects["wrench"]
    tcp_on_head = w.pose("bolt") @ trans(0, 0, 0.039)  # half a head height below the top
    for angle, expect in ((np.deg2rad(20.0), False), (0.0, True)):
        # TCP z down the bolt axis, jaw at `angle` to the head's flats
        T_tcp = tcp_on_head @ rot_z_T(angle) @ rot_x_T(np.pi)
        T_mount = T_tcp @ inv_T(wrench.tcp) @ inv_T(trans(0, 0, 0.03) @ inv_T(wrench.grasps[0]))
        w.reset_standin("left", T_mount @ inv_T(trans(0, 0, 0.035)))
        w.unmount("left", trans(0.3, -0.2, 0.0))
        w.mount("left", "wrench", trans(0, 0, 0.03) @ inv_T(wrench.grasps[0]))
        ph.update()
        assert ("wrench" in w.engaged) is expect
    before = w.carrier_joints("bolt")[1]
    ph.engaged_at["wrench"] -= np.deg2rad(10.0)  # as if the jaw had just turned 10 deg
    ph.update()
    assert w.carrier_joints("bolt")[1] - before == pytest.approx(np.deg2rad(10.0), abs=1e-3)


def test_screw_thread_advances_with_the_turn(cat):
    objs = {i: object_model(cat.get(i)) for i in ("baseboard", "screw")}
    w = World(objs, {"baseboard": BOARD, "screw": BOARD @ trans(-0.045, 0, 0.0)})
    w.set_object_pose("screw", BOARD @ trans(-0.045, 0, -0.015))  # tip 7 mm into the round hole
    si = AssemblyPhysics(w).try_seat("screw")
    assert si is not None
    s0, _ = w.carrier_joints("screw")
    w.turn_seated("screw", np.pi)
    s1, _ = w.carrier_joints("screw")
    assert s0 - s1 == pytest.approx(cat.get("screw").thread_pitch / 2, rel=1e-6)


def test_tools_rest_apart_and_stay_where_they_were_put(cat):
    """The tools' rests leave a gap between their footprints: no tool leans on another (one
    that did fell over once the other was mounted)."""
    from executor.sim.contacts import footprint_of
    from executor.sim.scene import TOOL_GAP, random_setup

    tools = ["hammer", "screwdriver", "wrench"]
    setup = random_setup(cat, ["baseboard", *tools], np.random.default_rng(0))
    sides = []  # (right edge, left edge) of each tool's footprint, y in the base frame
    for t in tools:
        _, _, y0, y1 = footprint_of(cat.get(t))
        y = float(np.asarray(setup.rests[t])[1, 3])
        sides.append((y + y0, y + y1))
    for k in range(1, len(sides)):
        assert sides[k - 1][0] - sides[k][1] >= TOOL_GAP - 1e-9  # each next tool farther out, clear of the last
    objects = {o: object_model(cat.get(o)) for o in setup.placements}
    from robots import baxter

    world = World(objects, setup.placements, robot=baxter.load(), fixed=setup.fixed)  # the table
    start = {t: world.pose(t).copy() for t in tools}
    mujoco.mj_step(world.model, world.data, nstep=500)
    for t in tools:
        assert np.linalg.norm(world.pose(t)[:3, 3] - start[t][:3, 3]) < 0.003, t
        assert world.pose(t)[2, 2] > np.cos(np.deg2rad(3.0)), t
