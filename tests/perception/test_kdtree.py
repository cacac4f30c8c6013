"""The compiled k-d tree and kernels answer as scipy / open3d / plain numpy do."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from perception.consensus import count_inliers, edge_filter
from perception.descriptor_match import nearest_descriptors
from perception.icp import icp_point_to_plane
from perception.kdtree import KDTree, LazyNormals, bounds, estimate_normals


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
    # Normals estimated on first match (normals=None) give the pose eager normals give.
    eager = icp_point_to_plane(src, tgt, estimate_normals(tree, 0.012, 30), tree, np.eye(4), 0.02, 60)
    lazy = LazyNormals(len(tgt), 0.012, 30)
    assert np.array_equal(eager, icp_point_to_plane(src, tgt, lazy, tree, np.eye(4), 0.02, 60))
    half = src[src[:, 0] < 0]  # a partial view: only the points it reaches get a normal
    lazy_half = LazyNormals(len(tgt), 0.012, 30)
    t_half = icp_point_to_plane(half, tgt, lazy_half, tree, np.eye(4), 0.02, 60)
    assert np.array_equal(t_half, icp_point_to_plane(half, tgt, estimate_normals(tree, 0.012, 30), tree, np.eye(4), 0.02, 60))
    assert 0 < lazy_half.known.sum() < 0.6 * len(tgt)
    # Normals flipped (as oriented normals are) give the same pose to the bit.
    flipped = estimate_normals(tree, 0.012, 30) * np.where(np.arange(len(tgt)) % 3 == 0, -1.0, 1.0)[:, None]
    assert np.array_equal(eager, icp_point_to_plane(src, tgt, flipped, tree, np.eye(4), 0.02, 60))
    with pytest.raises(ValueError):
        icp_point_to_plane(src, tgt, LazyNormals(5, 0.012, 30), tree, np.eye(4), 0.02, 60)


def test_normals_match_open3d() -> None:
    # A wavy sheet and a sphere: curved surfaces, 8,000 points, some points with > 40
    # neighbours in the radius (the max_nn cut) and a few isolated points (< 3 neighbours).
    rng = np.random.default_rng(4)
    uv = rng.uniform(-0.1, 0.1, size=(5000, 2))
    sheet = np.column_stack([uv, 0.01 * np.sin(30 * uv[:, 0]) * np.cos(20 * uv[:, 1])])
    ball = rng.normal(size=(3000, 3))
    ball = 0.05 * ball / np.linalg.norm(ball, axis=1, keepdims=True) + [0.3, 0, 0]
    pts = np.vstack([sheet, ball, [[2.0, 2.0, 2.0], [-2.0, 0.0, 0.0]]])
    ours = estimate_normals(KDTree(pts), 0.012, 40)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=0.012, max_nn=40))
    ref = np.asarray(pcd.normals)
    cos = np.abs(np.einsum("ij,ij->i", ours, ref))  # the sign is free (unoriented)
    assert np.allclose(np.linalg.norm(ours, axis=1), 1.0)
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 0.01
    assert np.array_equal(ours[-2:], [[0, 0, 1], [0, 0, 1]])  # isolated: open3d's default
    assert np.array_equal(ours, estimate_normals(KDTree(pts), 0.012, 40))  # repeatable
    with pytest.raises(ValueError):
        estimate_normals(KDTree(pts), 0.0, 40)


def test_nearest_descriptors_match_scipy() -> None:
    # FPFH-like: non-negative 33-bin histograms with large norms (cancellation in |a|^2+|b|^2-2ab).
    rng = np.random.default_rng(5)
    a = rng.gamma(1.0, 30.0, size=(400, 33))
    b = np.vstack([rng.gamma(1.0, 30.0, size=(900, 33)), a[:50] + 1e-9])  # near-duplicates
    for k_a, k_b in ((1, 1), (3, 1), (1, 3)):
        ab, ba = nearest_descriptors(a, b, k_a, k_b)
        assert ab.shape == (400, k_a) and ba.shape == (950, k_b)
        assert np.array_equal(ab, cKDTree(b).query(a, k=k_a)[1].reshape(400, -1))
        assert np.array_equal(ba, cKDTree(a).query(b, k=k_b)[1].reshape(950, -1))
    ab, ba = nearest_descriptors(a[:2], b, 1, 5)  # k capped at the other set's size
    assert ba.shape == (950, 2)
    with pytest.raises(ValueError):
        nearest_descriptors(a, b[:, :5])
    with pytest.raises(ValueError):
        nearest_descriptors(a[:0], b)


def test_warm_up_calls_every_kernel() -> None:
    """After `warm_up` (what setup.sh runs), a registration compiles nothing more: every kernel
    it calls from Python was called, with the signatures in use."""
    import numba

    from perception import compiled, consensus, descriptor_match, icp, kdtree
    from perception.registration import register

    compiled.warm_up()  # a kernel whose signature changed fails here
    kernels = [
        f
        for m in (kdtree, icp, consensus, descriptor_match)
        for f in vars(m).values()
        if isinstance(f, numba.core.registry.CPUDispatcher)
    ]
    assert len(kernels) >= 10
    before = [len(f.signatures) for f in kernels]
    assert sum(before) >= 10
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(0, 0.1, 3000), rng.uniform(0, 0.05, 3000), rng.normal(0, 2e-4, 3000)])
    pts[:, 2] += 0.02 * np.sin(40 * pts[:, 0])
    register(pts, pts @ Rotation.from_euler("z", 20, degrees=True).as_matrix().T, seed=0)
    grew = [f.__name__ for f, n in zip(kernels, before, strict=True) if len(f.signatures) != n]
    assert not grew, f"compiled on first use, not by warm_up: {grew}"
