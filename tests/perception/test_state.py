"""perception.state: the pose of a part in its reference part's frame (Eq. 14-16)."""

from __future__ import annotations

import math

import numpy as np
import open3d as o3d
import pytest

from domains.catalogue import Symmetry
from domains.errors import InputError
from domains.se3 import pose_error
from domains.state import AssemblyState
from perception.state import estimate_state, euler_deg


def _pose(x: float, y: float, z: float, yaw_deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    t = np.eye(4)
    t[:2, :2] = [[c, -s], [s, c]]
    t[:3, 3] = [x, y, z]
    return t


def _pts(mesh: o3d.geometry.TriangleMesh, n: int) -> np.ndarray:
    return np.asarray(mesh.sample_points_uniformly(n).points)


BOARD = o3d.geometry.TriangleMesh.create_box(0.15, 0.10, 0.02).translate((-0.075, -0.05, -0.02))
BOARD += o3d.geometry.TriangleMesh.create_box(0.03, 0.03, 0.01).translate((-0.075, -0.05, 0.0))
PEG = o3d.geometry.TriangleMesh.create_box(0.02, 0.012, 0.03).translate((-0.01, -0.006, 0.0))
PEG += o3d.geometry.TriangleMesh.create_box(0.006, 0.012, 0.01).translate((0.01, -0.006, 0.02))


def _assembled(board: np.ndarray, part: np.ndarray, state: np.ndarray, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    moved = part @ state[:3, :3].T + state[:3, 3]
    world = _pose(0.3, -0.1, 0.05, 137.0)
    both = np.vstack([board, moved])
    return both @ world[:3, :3].T + world[:3, 3] + rng.normal(scale=0.0005, size=both.shape)


def test_estimates_pose_of_part_on_board() -> None:
    board, part = _pts(BOARD, 20000), _pts(PEG, 4000)
    truth = _pose(0.043, 0.01, 0.0, 25.0)
    est = estimate_state(part, board, _assembled(board, part, truth, 1), seed=0)
    assert np.linalg.norm(est.matrix[:3, 3] - truth[:3, 3]) < 0.002
    assert math.degrees(pose_error(est.matrix, truth)[1]) < 2.0
    assert est.rms_m < 0.002 and est.fitness > 0.3
    assert est.translation_mm[0] == pytest.approx(43.0, abs=2.0)
    assert isinstance(est.state, AssemblyState)
    assert np.allclose(est.state.matrix, est.matrix)


def test_symmetric_part_takes_solution_nearest_previous_state() -> None:
    """A 2-fold part rotated by 30 deg: 30 and -150 look the same; 30 is nearer the previous 0."""
    sym_part = o3d.geometry.TriangleMesh.create_box(0.03, 0.012, 0.02).translate((-0.015, -0.006, 0.0))
    board, part = _pts(BOARD, 20000), _pts(sym_part, 4000)
    truth = _pose(0.043, 0.0, 0.0, 30.0)
    est = estimate_state(
        part, board, _assembled(board, part, truth, 2),
        previous=_pose(0.043, 0.0, 0.0, 0.0), symmetry=Symmetry((0.0, 0.0, 1.0), 2), seed=0,
    )
    assert est.euler_deg[2] == pytest.approx(30.0, abs=3.0)
    assert len(est.alternatives) >= 2


def test_euler_angles_follow_eq15() -> None:
    from scipy.spatial.transform import Rotation

    t = np.eye(4)
    t[:3, :3] = Rotation.from_euler("ZYX", [40.0, -20.0, 10.0], degrees=True).as_matrix()
    psi, theta, phi = euler_deg(t)
    assert (psi, theta, phi) == pytest.approx((10.0, -20.0, 40.0))


def test_rejects_malformed_previous_state() -> None:
    board, part = _pts(BOARD, 2000), _pts(PEG, 500)
    with pytest.raises(InputError, match="4x4"):
        estimate_state(part, board, board, previous=np.eye(3))


def _screw_mesh() -> o3d.geometry.TriangleMesh:
    """A screw-like part in its own frame: 10 mm shank z = 0..0.05, 20 mm head z = 0.05..0.058."""
    shank = o3d.geometry.TriangleMesh.create_cylinder(0.005, 0.05, 32).translate((0, 0, 0.025))
    head = o3d.geometry.TriangleMesh.create_cylinder(0.010, 0.008, 32).translate((0, 0, 0.054))
    tab = o3d.geometry.TriangleMesh.create_box(0.018, 0.004, 0.004).translate((-0.009, -0.002, 0.058))
    return shank + head + tab


def test_screw_search_finds_sunk_part_from_its_visible_head() -> None:
    """Only the head shows (the shank is inside the board): slide 40 mm and turn 30 deg from S_{i-1}."""
    from domains.catalogue import Symmetry as Sym
    from perception.registration import Registration, clean_pcd, prepare
    from perception.state import _screw_search

    part = _pts(_screw_mesh(), 6000)
    truth = _pose(-0.045, 0.0, -0.040, 30.0)
    prev = _pose(-0.045, 0.0, 0.0, 0.0)
    t_asm_ref = _pose(0.3, -0.1, 0.05, 137.0)
    moved = part @ truth[:3, :3].T + truth[:3, 3]
    head = moved[moved[:, 2] > 0.0101]  # the board's top is at z = 0 in its frame
    patch = head @ t_asm_ref[:3, :3].T + t_asm_ref[:3, 3]
    patch += np.random.default_rng(3).normal(scale=0.0003, size=patch.shape)
    reg0 = Registration(np.eye(4), 0.0, 1.0, 0.002)
    model = prepare(clean_pcd(part, "part model"), 0.002)
    state, reg = _screw_search(model, patch, t_asm_ref, np.eye(4), prev, Sym((0, 0, 1), 2), 0.002, reg0)
    assert state[:3, 3] * 1000 == pytest.approx(truth[:3, 3] * 1000, abs=1.0)
    err = min(pose_error(state @ g, truth)[1] for g in Sym((0, 0, 1), 2).rotations())
    assert math.degrees(err) < 3.0
    assert reg.coverage > 0.9 and np.allclose(reg.transform, t_asm_ref @ state)


def test_symmetric_part_never_flips_its_axis_from_previous_state() -> None:
    board, part = _pts(BOARD, 20000), _pts(_screw_mesh(), 4000)
    truth = _pose(0.043, 0.0, -0.03, 0.0)
    est = estimate_state(
        part, board, _assembled(board, part, truth, 4), previous=_pose(0.043, 0.0, 0.0, 0.0),
        symmetry=Symmetry((0.0, 0.0, 1.0), 2), seed=0,
    )
    assert est.matrix[2, 2] > 0.0  # the part's axis still points up the board's z
    assert est.matrix[2, 3] == pytest.approx(-0.03, abs=0.003)
