"""Template extraction: objects on the turntable / table come out one cluster each."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from domains.errors import CloudError
from perception.extraction import Plane, extract_objects, fit_plane
from perception.io import read_cloud
from perception.sim.camera import Body, RGBDCamera
from perception.sim.turntable import Turntable


def _box(size, color) -> o3d.geometry.TriangleMesh:
    m = o3d.geometry.TriangleMesh.create_box(width=size[0], height=size[1], depth=size[2])
    m.translate((-size[0] / 2, -size[1] / 2, 0.0))
    m.paint_uniform_color(color)
    return m


def _rig_frame(objects: list[Body], angle: float = 0.4):
    tt = Turntable(camera=RGBDCamera().scaled(320, 240))
    return tt, tt.view(objects, angle, seed=1)


def test_fit_plane_recovers_noisy_plane_oriented_to_viewpoint() -> None:
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.5, 0.5, (3000, 2))
    pts = np.column_stack([xy, 0.8 + rng.normal(0, 0.001, 3000)])
    out = rng.uniform(-0.5, 0.5, (300, 3))
    plane, mask = fit_plane(np.vstack([pts, out]), threshold=0.004)
    assert np.allclose(plane.normal, [0, 0, -1], atol=0.01)  # towards the origin (the sensor)
    assert abs(plane.d - 0.8) < 0.002
    assert mask[:3000].mean() > 0.95


def test_extracts_two_separate_objects_from_the_rig_with_calibrated_plane() -> None:
    objs = [
        Body(_box((0.20, 0.10, 0.02), (0.8, 0.1, 0.1)), np.eye(4), "board"),
        Body(_box((0.03, 0.03, 0.06), (0.2, 0.2, 0.7)), _at(0.0, 0.09), "block"),
    ]
    tt, frame = _rig_frame(objs)
    T_cam_top = tt.T_cam_top(0.4)
    clusters = extract_objects(
        frame.cloud(), plane=Plane.from_pose(T_cam_top), region_center=T_cam_top[:3, 3],
        region_radius=tt.radius_m, min_points=30,
    )
    assert len(clusters) == 2
    truth = frame.labels[np.isfinite(frame.depth)]
    counts = [int((truth == i).sum()) for i in (0, 1)]
    got = sorted(len(c) for c in clusters)
    # nearly every visible object pixel is extracted, and nothing of the turntable or desk
    assert got[1] == pytest.approx(counts[0], rel=0.1) and got[0] == pytest.approx(counts[1], rel=0.2)
    red = max(clusters, key=len)
    assert red.shape[1] == 6 and red[:, 3].mean() > 0.5 > red[:, 5].mean()


def _at(x: float, y: float) -> np.ndarray:
    T = np.eye(4)
    T[:2, 3] = (x, y)
    return T


def test_fits_support_plane_when_not_given() -> None:
    objs = [Body(_box((0.06, 0.06, 0.08), (0.2, 0.6, 0.2)), np.eye(4), "block")]
    tt, frame = _rig_frame(objs)
    T = tt.T_cam_top(0.0)
    clusters = extract_objects(frame.cloud(), region_center=T[:3, 3], region_radius=tt.radius_m,
                               max_distance=0.85, min_points=30)
    # with the desk cropped by distance, the turntable top is the dominant plane
    assert len(clusters) == 1
    assert clusters[0][:, 4].mean() > 0.45  # green block


def test_empty_turntable_gives_no_objects_and_bad_input_is_refused() -> None:
    tt, frame = _rig_frame([Body(_box((0.01, 0.01, 0.0001), (0.5, 0.5, 0.5)))])
    T = tt.T_cam_top(0.4)
    assert extract_objects(frame.cloud(), plane=Plane.from_pose(T), region_center=T[:3, 3],
                           region_radius=tt.radius_m) == []
    with pytest.raises(CloudError):
        extract_objects(np.full((5, 5, 3), np.nan))
    assert extract_objects(np.array([[0.0, 0.0, 0.5]])) == []


def test_real_stereo_cloud_mug_is_one_cluster(reference_dir) -> None:
    cloud = read_cloud(reference_dir / "pointclouds" / "table_scene_mug_stereo_textured.pcd")
    clusters = extract_objects(cloud, max_distance=1.5, plane_threshold=0.006, min_points=100)
    assert clusters, "no object found"
    mug = clusters[0]
    assert len(mug) > 10 * sum(len(c) for c in clusters[1:])  # the mug dominates what is left
    ext = mug[:, :3].max(axis=0) - mug[:, :3].min(axis=0)
    assert 0.08 < ext.max() < 0.2  # a mug, ~9 cm body + handle, not the table
    xyz = cloud.reshape(-1, 6)[:, :3]
    xyz = xyz[np.isfinite(xyz).all(axis=1) & (np.linalg.norm(xyz, axis=1) < 1.5)]
    plane, _ = fit_plane(xyz, threshold=0.006)
    h = plane.height(mug[:, :3])
    assert 0.08 < np.percentile(h, 99) < 0.13  # about a mug's height above the table


def test_large_clouds_are_clustered_through_voxels_with_the_same_answer(monkeypatch) -> None:
    import perception.extraction as ex

    rng = np.random.default_rng(0)
    a = rng.uniform(0.0, 0.05, (3000, 3))
    b = rng.uniform(0.0, 0.05, (3000, 3)) + [0.2, 0.0, 0.0]
    pts = np.vstack([a, b])
    direct = ex.cluster(pts)
    monkeypatch.setattr(ex, "MAX_CLUSTER_POINTS", 500)
    via_voxels = ex.cluster(pts)  # eps from the representatives' spacing
    for labels in (direct, via_voxels):
        assert len(set(labels[:3000])) == 1 and len(set(labels[3000:])) == 1
        assert labels[0] != labels[-1] and labels.min() >= 0
