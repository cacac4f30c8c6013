"""The compiled k-d tree and kernels answer as scipy / plain numpy do."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from perception.kdtree import KDTree, bounds, count_inliers, edge_filter
from perception.registration import icp_point_to_plane


@pytest.mark.parametrize("bound", [np.inf, 0.02, 0.004])
def test_query_matches_scipy(bound: float) -> None:
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(3000, 3)) * [0.1, 0.05, 0.01]
    q = rng.normal(size=(5000, 3)) * 0.1
    d, j = KDTree(pts).query(q, distance_upper_bound=bound)
    d0, j0 = cKDTree(pts).query(q, k=1, distance_upper_bound=bound)
    assert np.array_equal(d, d0)
    assert np.array_equal(j, j0)  # missing neighbours are index n, as scipy's


def test_degenerate_clouds() -> None:
    # Points piling up towards one end make a deep, unbalanced tree (sliding midpoint).
    line = np.zeros((200, 3))
    line[:, 0] = 2.0 ** -np.arange(200.0)
    q = np.array([[1e-9, 0.0, 0.0], [0.3, 0.0, 0.0], [5.0, 1.0, 0.0]])
    d, j = KDTree(line).query(q)
    d0, j0 = cKDTree(line).query(q, k=1)
    assert np.allclose(d, d0) and np.array_equal(j[1:], j0[1:])
    same = np.ones((50, 3))  # all equal: one leaf
    assert np.all(KDTree(same).query(np.zeros((2, 3)))[0] == pytest.approx(np.sqrt(3.0)))
    assert KDTree(np.zeros((1, 3))).query(np.ones((1, 3)), distance_upper_bound=1.0)[1][0] == 1
    with pytest.raises(ValueError):
        KDTree(np.empty((0, 3)))
    with pytest.raises(ValueError):
        KDTree(line).query(q, k=2)


def test_nearest_other_is_scipys_second_neighbour() -> None:
    rng = np.random.default_rng(2)
    pts = rng.uniform(size=(2000, 3))
    pts[10] = pts[11]  # a duplicate: its nearest other point is at 0
    rows = np.arange(0, 2000, 7)
    d0, _ = cKDTree(pts).query(pts[rows], k=2)
    got = KDTree(pts).nearest_other(rows)
    assert np.array_equal(got, d0[:, 1])
    assert KDTree(pts).nearest_other(np.array([10]))[0] == 0.0


def test_kernels_match_numpy() -> None:
    rng = np.random.default_rng(3)
    ps = rng.normal(size=(400, 3))
    pt = ps + rng.normal(scale=0.05, size=ps.shape)
    ts = np.tile(np.eye(4), (30, 1, 1))
    ts[:, :3, :3] = Rotation.from_rotvec(rng.normal(scale=0.05, size=(30, 3))).as_matrix()
    ts[:, :3, 3] = rng.normal(scale=0.05, size=(30, 3))
    moved = np.einsum("bij,kj->bki", ts[:, :3, :3], ps) + ts[:, None, :3, 3]
    want = (((moved - pt) ** 2).sum(axis=2) < 0.1**2).sum(axis=1)
    assert np.array_equal(count_inliers(ts, ps, pt, 0.1), want)

    pp = np.hstack([ps, pt])
    idx = rng.integers(0, len(ps), size=(2000, 3))
    ok = np.ones(len(idx), bool)
    for u, v in ((0, 1), (1, 2), (2, 0)):
        ea = ((pp[idx[:, u], :3] - pp[idx[:, v], :3]) ** 2).sum(axis=1)
        eb = ((pp[idx[:, u], 3:] - pp[idx[:, v], 3:]) ** 2).sum(axis=1)
        ok &= (np.minimum(ea, eb) >= 0.81 * np.maximum(ea, eb)) & (ea > 0.01)
    assert np.array_equal(edge_filter(pp, idx, 0.01), np.flatnonzero(ok))

    lo, hi = bounds(ps)
    assert np.array_equal(lo, ps.min(axis=0)) and np.array_equal(hi, ps.max(axis=0))


def test_icp_recovers_a_small_motion_repeatably() -> None:
    # A wavy sheet (all six motions observable), moved by 2 deg / 3 mm.
    g = np.linspace(-0.1, 0.1, 60)
    x, y = np.meshgrid(g, g)
    tgt = np.stack([x.ravel(), y.ravel(), 0.01 * np.sin(40 * x.ravel()) * np.cos(30 * y.ravel())], axis=1)
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(tgt))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(12))
    truth = np.eye(4)
    truth[:3, :3] = Rotation.from_euler("xyz", [1.0, -1.5, 2.0], degrees=True).as_matrix()
    truth[:3, 3] = [0.003, -0.002, 0.001]
    src = (tgt - truth[:3, 3]) @ truth[:3, :3]  # truth maps src onto tgt
    tree = KDTree(tgt)
    t1 = icp_point_to_plane(src, tgt, np.asarray(pcd.normals), tree, np.eye(4), 0.02, 60)
    t2 = icp_point_to_plane(src, tgt, np.asarray(pcd.normals), tree, np.eye(4), 0.02, 60)
    assert np.array_equal(t1, t2)
    assert np.abs(t1 - truth).max() < 1e-4
