"""Turntable fusion: known angles give a model on the true surface; axis ICP repairs angle errors."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from domains.errors import CloudError
from perception.modelling import fuse_views
from perception.sim.camera import Body, RGBDCamera
from perception.sim.turntable import Turntable, object_views


def _box(size, color, at) -> o3d.geometry.TriangleMesh:
    m = o3d.geometry.TriangleMesh.create_box(width=size[0], height=size[1], depth=size[2])
    m.translate(np.asarray(at) - [size[0] / 2, size[1] / 2, 0.0])
    m.paint_uniform_color(color)
    return m


@pytest.fixture(scope="module")
def scan():
    # an asymmetric object off the axis: an angle error moves its points by millimetres
    mesh = _box((0.08, 0.04, 0.03), (0.8, 0.2, 0.1), (0.05, 0, 0)) + _box((0.02, 0.02, 0.05), (0.2, 0.2, 0.8), (0.08, 0.01, 0.03))
    tt = Turntable(camera=RGBDCamera().scaled(320, 240))
    frames, angles = tt.scan([Body(mesh)], 8, seed=0)
    views = object_views(tt, frames, angles)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    return tt, views, angles, scene


def _surface_error(scene, model: np.ndarray) -> float:
    d = scene.compute_distance(o3d.core.Tensor(model[:, :3].astype(np.float32))).numpy()
    return float(np.mean(d))


def test_fused_model_lies_on_the_true_surface_in_the_turntable_frame(scan) -> None:
    tt, views, angles, scene = scan
    model = fuse_views(views, angles, tt.T_cam_top(0.0))
    assert model.shape[1] == 6 and len(model) > 1000
    assert _surface_error(scene, model) < 0.0015
    # all sides seen: the model spans the object's true extent (x 0.01..0.09 m)
    assert model[:, 0].min() < 0.015 and model[:, 0].max() > 0.085


def test_axis_icp_repairs_wrong_motor_angles(scan) -> None:
    tt, views, angles, scene = scan
    rng = np.random.default_rng(1)
    wrong = angles + np.deg2rad(rng.normal(0.0, 4.0, len(angles)))
    wrong[0] = angles[0]
    raw = _surface_error(scene, fuse_views(views, wrong, tt.T_cam_top(0.0), refine_icp=False))
    fixed = _surface_error(scene, fuse_views(views, wrong, tt.T_cam_top(0.0), refine_icp=True))
    # measured: 1.76 mm -> 1.38 mm mean surface error (noise alone gives ~1.1 mm)
    assert fixed < 0.9 * raw


def test_fuse_views_rejects_mismatched_or_empty_input(scan) -> None:
    tt, views, angles, _ = scan
    with pytest.raises(CloudError, match="angles"):
        fuse_views(views, angles[:-1], tt.T_cam_top(0.0))
    with pytest.raises(CloudError):
        fuse_views([], [], tt.T_cam_top(0.0))
    with pytest.raises(CloudError):
        fuse_views([np.full((4, 3), np.nan)], [0.0], tt.T_cam_top(0.0))


def test_fuse_views_of_a_single_point_is_that_point_in_the_turntable_frame() -> None:
    T = np.eye(4)
    T[:3, 3] = (0.0, 0.0, 0.7)
    model = fuse_views([np.array([[0.01, 0.0, 0.7]])], [np.pi / 2], T)
    assert model.shape == (1, 3) and np.allclose(model[0], [0.0, -0.01, 0.0])
