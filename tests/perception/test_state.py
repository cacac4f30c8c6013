"""perception.state: the pose of a part in its reference part's frame (Eq. 14-16)."""

from __future__ import annotations

import math

import numpy as np
import open3d as o3d
import pytest

from domains.catalogue import Symmetry
from domains.errors import InputError
from domains.state import AssemblyState
from perception.state import estimate_state, euler_deg, rotation_angle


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
    assert math.degrees(rotation_angle(est.matrix, truth)) < 2.0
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
