"""perception.registration: global registration with no initial guess."""

from __future__ import annotations

import math

import numpy as np
import open3d as o3d
import pytest

from domains.errors import CloudError
from perception.registration import Registration, register


def _sample(mesh: o3d.geometry.TriangleMesh, n: int, seed: int = 0) -> np.ndarray:
    """n points on the mesh; open3d samples from its global generator, so seed it first."""
    o3d.utility.random.seed(seed)
    return np.asarray(mesh.sample_points_uniformly(n).points)


def _bolt_points(n: int = 4000, seed: int = 1) -> np.ndarray:
    head = o3d.geometry.TriangleMesh.create_box(0.018, 0.018, 0.008)
    head.translate((-0.009, -0.009, 0.0))
    shaft = o3d.geometry.TriangleMesh.create_cylinder(0.004, 0.05, resolution=40)
    shaft.translate((0.0, 0.0, -0.025))
    rng = np.random.default_rng(seed)
    pts = _sample(head + shaft, n, seed)
    return pts[rng.permutation(len(pts))]


def _asym_points(n: int = 6000) -> np.ndarray:
    """An L-shaped bracket with a peg: no symmetry."""
    a = o3d.geometry.TriangleMesh.create_box(0.12, 0.03, 0.02)
    b = o3d.geometry.TriangleMesh.create_box(0.03, 0.08, 0.02)
    c = o3d.geometry.TriangleMesh.create_cylinder(0.006, 0.03, resolution=30)
    c.translate((0.1, 0.015, 0.035))
    return _sample(a + b + c, n)


def _pose(seed: int) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    t = np.eye(4)
    t[:3, :3] = Rotation.random(random_state=seed).as_matrix()
    t[:3, 3] = np.random.default_rng(seed).normal(scale=0.1, size=3)
    return t


def _move(pts: np.ndarray, t: np.ndarray) -> np.ndarray:
    return pts @ t[:3, :3].T + t[:3, 3]


def _pose_errors(t_est: np.ndarray, t_true: np.ndarray, at: np.ndarray) -> tuple[float, float]:
    """(distance in m between where the two poses put the point `at`, rotation gap in deg)."""
    shift = np.linalg.norm(_move(at[None], t_est) - _move(at[None], t_true))
    cos = (np.trace(t_est[:3, :3].T @ t_true[:3, :3]) - 1.0) / 2.0
    return float(shift), float(np.degrees(np.arccos(min(1.0, cos))))


def _head_error(pts: np.ndarray, t_est: np.ndarray, t_true: np.ndarray) -> float:
    head = pts[pts[:, 2] > 0.001].mean(axis=0)
    return float(np.linalg.norm(_move(head[None], t_est) - _move(head[None], t_true)))


def test_bolt_to_flipped_bolt_needs_initial_alignment() -> None:
    """Fig. 16: plain ICP falls into a local minimum; initial alignment + ICP succeeds."""
    pts = _bolt_points()
    flip = np.eye(4)
    flip[:3, :3] = np.diag([1.0, -1.0, -1.0])
    flip[:3, 3] = [0.01, 0.02, 0.0]
    target = _move(pts, flip)
    reg = o3d.pipelines.registration
    icp = reg.registration_icp(
        o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)),
        o3d.geometry.PointCloud(o3d.utility.Vector3dVector(target)),
        0.005,
        np.eye(4),
    )
    assert _head_error(pts, np.asarray(icp.transformation), flip) > 0.005  # plain ICP fails
    ours = register(pts, target, seed=0)
    assert _head_error(pts, ours.transform, flip) < 0.001
    assert ours.fitness > 0.95 and ours.inlier_rmse < 0.001
    assert ours.confident


def test_partial_noisy_view_with_outliers_is_registered() -> None:
    model = _asym_points()
    rng = np.random.default_rng(3)
    t = _pose(7)
    keep = (model - model.mean(0)) @ np.array([0.6, 0.8, 0.0]) > -0.01  # a partial view
    src = model[keep] + rng.normal(scale=0.0015, size=(int(keep.sum()), 3))
    lo, hi = src.min(0), src.max(0)
    src = np.vstack([src, lo + rng.random((150, 3)) * (hi - lo)])  # 150 outliers
    res = register(src, _move(model, t), seed=0)
    assert isinstance(res, Registration)
    err_t = np.linalg.norm(res.transform[:3, 3] - t[:3, 3])
    cos = (np.trace(res.transform[:3, :3].T @ t[:3, :3]) - 1) / 2
    assert err_t < 0.003 and np.degrees(np.arccos(np.clip(cos, -1, 1))) < 2.0
    assert 0.0 <= res.fitness <= 1.0 and res.fitness > 0.7


def test_same_seed_gives_same_result() -> None:
    model = _asym_points(3000)
    target = _move(model, _pose(2))
    a = register(model, target, seed=5)
    b = register(model, target, seed=5)
    assert np.array_equal(a.transform, b.transform) and a.fitness == b.fitness


def test_partial_view_registration_is_repeatable_bit_for_bit() -> None:
    """The whole pipeline (consensus, flips, coarse and fine ICP, tie-breaks) on a noisy
    partial view with outliers: the same inputs and seed give the identical result."""
    model = _asym_points(4000)
    rng = np.random.default_rng(5)
    keep = (model - model.mean(0)) @ np.array([0.0, 0.6, 0.8]) > -0.005
    src = model[keep] + rng.normal(scale=0.001, size=(int(keep.sum()), 3))
    src = np.vstack([src, src.min(0) + rng.random((80, 3)) * (src.max(0) - src.min(0))])
    target = _move(model, _pose(9))
    runs = [register(src, target, seed=3) for _ in range(3)]
    for r in runs[1:]:
        assert np.array_equal(r.transform, runs[0].transform)
        assert (r.fitness, r.inlier_rmse, r.coverage) == (runs[0].fitness, runs[0].inlier_rmse, runs[0].coverage)
        assert len(r.candidates) == len(runs[0].candidates)
        assert all(np.array_equal(a, b) for (a, _), (b, _) in zip(r.candidates, runs[0].candidates, strict=True))


def test_choose_voxel_matches_the_exact_spacing_rule() -> None:
    """The cheap spacing bound must not change the voxel: dense (diagonal rule) and sparse
    (spacing rule) clouds, against the rule computed with the exact median spacing."""
    from perception.registration import MIN_KEYPOINTS, choose_voxel, point_spacing

    def exact(a: np.ndarray, b: np.ndarray) -> float:
        diag = min(float(np.linalg.norm(np.ptp(x, axis=0))) for x in (a, b))
        sp = max(point_spacing(a), point_spacing(b))
        v = max(diag / 30.0, 1.5 * sp, 1e-5) if sp < diag / 4 else diag / 8.0
        n = min(len(np.unique(np.floor((x - x.min(axis=0)) / v), axis=0)) for x in (a, b))
        return v if n >= MIN_KEYPOINTS else min(v, max(v * math.sqrt(n / MIN_KEYPOINTS), 1.5 * sp, 1e-5))

    rng = np.random.default_rng(0)
    dense = _asym_points(20000)
    sparse = rng.random((400, 3)) * 0.1  # ~1 cm apart in a 10 cm cube
    lone = rng.random((12, 3))
    table = np.column_stack([rng.random((60000, 2)) * [1.2, 0.7], rng.normal(0, 1e-3, 60000)])
    for a, b in [(dense, dense[::3]), (sparse, dense), (dense, sparse), (lone, dense), (table, table)]:
        assert choose_voxel(a, b) == pytest.approx(exact(a, b), rel=1e-12)


def test_choose_voxel_keeps_enough_keypoints_on_a_scene() -> None:
    """A 1.2 m table with a mug-sized cylinder: 1/30 of the diagonal (46 mm) leaves ~400
    voxels and the mug ~2 across; the voxel is made finer until the table has ~600."""
    from perception.registration import MIN_KEYPOINTS, choose_voxel

    rng = np.random.default_rng(1)
    table = np.column_stack([rng.random((80000, 2)) * [1.2, 0.7], rng.normal(0, 1e-3, 80000)])
    mug = _sample(o3d.geometry.TriangleMesh.create_cylinder(0.04, 0.1), 5000) + [0.6, 0.35, 0.05]
    scene = np.vstack([table, mug])
    diag = float(np.linalg.norm(np.ptp(scene, axis=0)))
    v = choose_voxel(scene, scene)
    assert v < 0.9 * diag / 30.0
    occupied = len(np.unique(np.floor((scene - scene.min(axis=0)) / v), axis=0))
    assert 0.8 * MIN_KEYPOINTS <= occupied <= 1.5 * MIN_KEYPOINTS


def test_unrelated_clouds_are_not_confident() -> None:
    sphere = _sample(o3d.geometry.TriangleMesh.create_sphere(0.05), 3000)
    res = register(_asym_points(3000), sphere, seed=0)
    assert not res.confident


@pytest.mark.parametrize(
    "bad",
    [np.empty((0, 3)), np.full((100, 3), np.nan), np.zeros((1, 3)), np.zeros((10, 4))],
    ids=["empty", "all-nan", "single-point", "wrong-shape"],
)
def test_rejects_bad_clouds(bad: np.ndarray) -> None:
    with pytest.raises(CloudError):
        register(bad, _asym_points(500))


def test_rejects_oversize_cloud_without_work() -> None:
    big = np.broadcast_to(np.zeros(3), (5_000_001, 3))
    with pytest.raises(CloudError, match="5,000,000|5000000"):
        register(big, _asym_points(500))


def test_accepts_open3d_and_organized_clouds() -> None:
    model = _asym_points(3000)
    t = _pose(4)
    organized = np.full((60, 60, 3), np.nan)
    organized.reshape(-1, 3)[: len(model)] = _move(model, t)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(model))
    res = register(pcd, organized, seed=0)
    assert np.linalg.norm(res.transform[:3, 3] - t[:3, 3]) < 0.003


def test_registers_real_stereo_mug_onto_moved_copy(reference_dir) -> None:  # type: ignore[no-untyped-def]
    from perception.extraction import extract_objects
    from perception.io import read_cloud

    cloud = read_cloud(reference_dir / "pointclouds" / "table_scene_mug_stereo_textured.pcd")
    mug = max(extract_objects(cloud), key=len)
    t = _pose(11)
    moved = np.hstack([_move(mug[:, :3], t), mug[:, 3:]])
    res = register(mug, moved, seed=0)
    assert np.abs(res.transform - t).max() < 2e-3 and res.confident


def _mug_points(n: int = 60000) -> np.ndarray:
    """A mug-sized cup with a handle and a foot on one side: dense, no symmetry."""
    cup = o3d.geometry.TriangleMesh.create_cylinder(0.04, 0.1, resolution=60)
    handle = o3d.geometry.TriangleMesh.create_box(0.04, 0.012, 0.06)
    handle.translate((0.035, -0.006, -0.03))
    foot = o3d.geometry.TriangleMesh.create_box(0.03, 0.03, 0.02)
    foot.translate((-0.02, -0.055, -0.05))
    return _sample(cup + handle + foot, n)


def test_dense_clouds_are_aligned_finer_than_the_voxel() -> None:
    """A dense scan registered at a coarse voxel is finished at finer scales: without it the
    fine stage (voxel/2 = 7.5 mm here) leaves 0.2-0.3 mm and 0.2-0.4 deg."""
    pts = _mug_points()
    rng = np.random.default_rng(0)
    view = pts[pts[:, 1] < 0.01]
    view = view + rng.normal(0.0, 0.0005, view.shape)
    for seed in (0, 2):
        t = _pose(seed)
        res = register(view, _move(pts, t), voxel=0.015, seed=0)
        shift, angle = _pose_errors(res.transform, t, view.mean(axis=0))
        assert shift < 1e-4
        assert angle < 0.15


def test_registers_overlapping_real_stereo_scans(reference_dir) -> None:  # type: ignore[no-untyped-def]
    """Two crops of the real stereo scene overlapping by 40 % of its points, one moved and
    with 2 mm noise: within 3 mm and 0.3 deg, about the noise (1.2-2.3 mm, 0.08-0.1 deg;
    4.7-5.3 mm and 0.7 deg without the finish at the ~37 mm voxel of the keypoint rule, 20-30
    mm and 1-2 deg at the 65-70 mm of 1/30 of the scene's diagonal)."""
    from perception.io import as_points, read_cloud

    pts, _ = as_points(read_cloud(reference_dir / "pointclouds" / "table_scene_mug_stereo_textured.pcd"))
    x = pts[:, 0]
    src = pts[x < np.quantile(x, 0.7)]
    rest = pts[x > np.quantile(x, 0.3)]
    for seed in (0, 1):
        t = _pose(seed + 20)
        rng = np.random.default_rng(seed)
        res = register(src, _move(rest, t) + rng.normal(0.0, 0.002, rest.shape), seed=seed)
        shift, angle = _pose_errors(res.transform, t, src.mean(axis=0))
        assert shift < 3e-3
        assert angle < 0.3
