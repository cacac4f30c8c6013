"""perception.state: the final refinement of a symmetric part on its visible patch."""

from __future__ import annotations

import math

import numpy as np
import open3d as o3d
import pytest

from domains.catalogue import Symmetry
from domains.se3 import pose_error
from perception.axis_refine import axis_icp, refine_about_axis
from perception.registration import clean_pcd, prepare


def _pose(x: float, y: float, z: float, yaw_deg: float, tilt_deg: float = 0.0) -> np.ndarray:
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    t = np.eye(4)
    t[:2, :2] = [[c, -s], [s, c]]
    ct, st = math.cos(math.radians(tilt_deg)), math.sin(math.radians(tilt_deg))
    tilt = np.array([[1, 0, 0], [0, ct, -st], [0, st, ct]])
    t[:3, :3] = t[:3, :3] @ tilt
    t[:3, 3] = [x, y, z]
    return t


def _bolt() -> np.ndarray:
    """A square-headed bolt in its own frame (axis z): 20 x 20 x 10 mm head on a 10 mm shank."""
    shank = o3d.geometry.TriangleMesh.create_cylinder(0.005, 0.04, 32).translate((0, 0, 0.014))
    head = o3d.geometry.TriangleMesh.create_box(0.02, 0.02, 0.01).translate((-0.01, -0.01, 0.034))
    o3d.utility.random.seed(1)
    return np.asarray((shank + head).sample_points_uniformly(6000).points)


def _head_patch(part: np.ndarray, truth: np.ndarray, t_asm_ref: np.ndarray, seed: int) -> np.ndarray:
    moved = part @ truth[:3, :3].T + truth[:3, 3]
    head = moved[moved[:, 2] > 0.0005]  # what shows above the board's top (z = 0)
    out = head @ t_asm_ref[:3, :3].T + t_asm_ref[:3, 3]
    return out + np.random.default_rng(seed).normal(scale=0.0004, size=out.shape)


def test_refinement_keeps_the_demonstrated_axis_and_finds_the_turn() -> None:
    """Hammered bolt, only the head visible: a start tilted 4 deg and turned 6 deg is corrected."""
    part, sym = _bolt(), Symmetry((0.0, 0.0, 1.0), 4)
    truth = _pose(0.043, 0.0, -0.034, 30.0)
    t_asm_ref = _pose(0.3, -0.1, 0.05, 137.0)
    patch = _head_patch(part, truth, t_asm_ref, 5)
    start = _pose(0.0445, 0.001, -0.033, 36.0, tilt_deg=4.0)
    axis = np.array([0.0, 0.0, 1.0])  # the previous state's axis: hammering keeps it
    model = prepare(clean_pcd(part, "part model"), 0.002)
    state = refine_about_axis(model, patch, t_asm_ref, np.eye(4), start, sym, 0.002, axis)
    assert np.allclose(state[:3, :3] @ axis, axis, atol=1e-9)  # the axis is exactly kept
    err = min(pose_error(state @ g, truth)[1] for g in sym.rotations())
    assert math.degrees(err) < 1.5
    assert np.linalg.norm(state[:3, 3] - truth[:3, 3]) < 0.001


def test_turn_about_a_featureless_axis_stays_at_the_start() -> None:
    """A plain cylinder's turn is not fixed by the data: the anchored ICP keeps the start's turn."""
    o3d.utility.random.seed(2)
    cyl = np.asarray(o3d.geometry.TriangleMesh.create_cylinder(0.01, 0.02, 64)
                     .sample_points_uniformly(4000).points)
    rng = np.random.default_rng(7)
    src = cyl + rng.normal(scale=0.0005, size=cyl.shape) + [0.0005, -0.0004, 0.0]
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cyl))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.003, max_nn=30))
    from scipy.spatial import cKDTree

    axis = np.array([0.0, 0.0, 1.0])
    t = axis_icp(src, cyl, np.asarray(pcd.normals), cKDTree(cyl), np.eye(4), 0.004, 60, axis, 1.0)
    assert math.degrees(pose_error(t, np.eye(4))[1]) < 0.3  # unanchored: 0.7 deg
    assert np.linalg.norm(t[:2, 3] - [-0.0005, 0.0004]) < 0.0003  # the offset is still removed


def test_a_threaded_part_turns_by_its_slide_over_the_pitch() -> None:
    # Screwing a part a quarter pitch down (-z) turns it a quarter turn about +z (executor's
    # convention), whatever turn the registration gave; the position is kept.
    from perception.state import _helix_turn, euler_deg

    pitch = 0.01275
    prev = np.eye(4)
    prev[:3, 3] = [0.01, -0.02, 0.0]
    state = np.eye(4)
    c, s = np.cos(0.3), np.sin(0.3)
    state[:2, :2] = [[c, -s], [s, c]]  # the registration's (wrong) turn
    state[:3, 3] = [0.0102, -0.0199, -pitch / 4]
    out = _helix_turn(state, prev, Symmetry((0.0, 0.0, 1.0), 2), pitch)
    np.testing.assert_allclose(out[:3, 3], state[:3, 3], atol=1e-12)
    np.testing.assert_allclose(euler_deg(out), (0.0, 0.0, 90.0), atol=1e-9)


def test_thread_pitch_must_be_a_positive_length() -> None:
    from domains.errors import InputError
    from perception.state import estimate_state

    part = _bolt()
    with pytest.raises(InputError, match="thread_pitch"):
        estimate_state(part, part, part, thread_pitch=-0.01)


def _slotted_head(slot: bool = True) -> np.ndarray:
    """A round 20 mm screw head (axis z, top at z = 8 mm) with a 3 x 3 mm slot along x."""
    rng = np.random.default_rng(3)
    r = 0.010 * np.sqrt(rng.uniform(size=6000))
    a = rng.uniform(0, 2 * np.pi, size=6000)
    top = np.c_[r * np.cos(a), r * np.sin(a), np.full(6000, 0.008)]
    side_a = rng.uniform(0, 2 * np.pi, size=3000)
    side = np.c_[0.010 * np.cos(side_a), 0.010 * np.sin(side_a), rng.uniform(0, 0.008, size=3000)]
    if not slot:
        return np.vstack([top, side])
    inside = np.abs(top[:, 1]) < 0.0015
    floor = top[inside] - [0.0, 0.0, 0.003]
    wx = rng.uniform(-0.0099, 0.0099, size=2000)
    walls = np.c_[wx, np.where(rng.uniform(size=2000) < 0.5, -0.0015, 0.0015), rng.uniform(0.005, 0.008, size=2000)]
    return np.vstack([top[~inside], floor, walls, side])


@pytest.mark.parametrize("slot", [True, False])
def test_turn_scan_finds_a_slot_and_keeps_a_featureless_turn(slot: bool) -> None:
    """A slotted head 20 deg off is turned onto its slot; a plain one keeps the start's turn."""
    from perception.axis_refine import scan_turn

    part, sym = _slotted_head(slot), Symmetry((0.0, 0.0, 1.0), 2)
    truth = _pose(-0.045, 0.0, 0.0, 35.0)
    t_asm_ref = _pose(0.2, 0.1, 0.04, -60.0)
    moved = part @ truth[:3, :3].T + truth[:3, 3]
    patch = moved @ t_asm_ref[:3, :3].T + t_asm_ref[:3, 3]
    patch = patch + np.random.default_rng(4).normal(scale=0.0004, size=patch.shape)
    model = prepare(clean_pcd(part, "part model"), 0.002)
    start = _pose(-0.045, 0.0, 0.0, 55.0)
    out = scan_turn(np.asarray(model.fine.points), model.fine_normals, model.fine_tree, patch, t_asm_ref,
                     np.eye(4), start, sym, 0.002, math.pi)
    if slot:
        err = min(pose_error(out @ g, truth)[1] for g in sym.rotations())
        assert math.degrees(err) < 2.0
        np.testing.assert_allclose(out[:3, 2], [0.0, 0.0, 1.0], atol=1e-9)  # the axis is kept
    else:
        assert out is start
