"""The virtual Kinect: geometry, the depth error model, missing depth, determinism."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from domains.errors import InputError
from perception.sim.camera import KINECT_V1, Body, DepthErrorModel, RGBDCamera, look_at


def _plane(color=(0.8, 0.2, 0.2)) -> o3d.geometry.TriangleMesh:
    m = o3d.geometry.TriangleMesh.create_box(3.0, 3.0, 0.01)
    m.translate((-1.5, -1.5, -0.01))
    m.paint_uniform_color(color)
    return m


def _cube(size=0.1, color=(0.2, 0.6, 0.2)) -> o3d.geometry.TriangleMesh:
    m = o3d.geometry.TriangleMesh.create_box(size, size, size)
    m.translate((-size / 2, -size / 2, 0.0))
    m.paint_uniform_color(color)
    return m


def _top_view(z: float) -> np.ndarray:
    return look_at((0.0, 0.0, z), (0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0))


def test_ideal_camera_back_projects_to_true_geometry() -> None:
    cam = RGBDCamera(noise=None).scaled(160, 120)
    frame = cam.render([Body(_plane())], _top_view(0.7))
    assert np.allclose(frame.depth, 0.7, atol=1e-6)
    world = frame.world_cloud().reshape(-1, 6)
    assert np.allclose(world[:, 2], 0.0, atol=1e-6)  # every point on the plane z = 0
    assert frame.color.dtype == np.uint8 and frame.color.shape == (120, 160, 3)


def test_depth_noise_std_is_about_1_5_mm_at_0_7_m_and_grows_with_square() -> None:
    cam = RGBDCamera().scaled(160, 120)
    stds = []
    for z in (0.7, 1.4):
        d = cam.render([Body(_plane())], _top_view(z), seed=3).depth
        stds.append(np.nanstd(d[20:100, 30:130]))
    assert 1.2e-3 < stds[0] < 1.8e-3
    assert 3.2 < stds[1] / stds[0] < 4.8  # z^2 law: factor 4 for twice the distance
    assert np.isclose(DepthErrorModel().depth_std(0.7), 1.5e-3, rtol=0.05)


def test_depth_is_quantised_in_disparity() -> None:
    n = DepthErrorModel()
    d = RGBDCamera().scaled(160, 120).render([Body(_plane())], _top_view(0.7), seed=0).depth
    disp = n.focal_ir_px * n.baseline_m / d[np.isfinite(d)]
    steps = disp / n.disparity_step_px
    assert np.allclose(steps, np.round(steps), atol=1e-6)
    assert len(np.unique(np.round(d[np.isfinite(d)], 6))) < 40


def test_depth_missing_at_edges_and_on_dark_surfaces_but_not_on_flat_bright_ones() -> None:
    cam = RGBDCamera().scaled(320, 240)
    bodies = [Body(_plane(color=(0.8, 0.7, 0.6))), Body(_cube(color=(0.01, 0.01, 0.01)), name="dark")]
    frame = cam.render(bodies, look_at((0.3, -0.3, 0.6), (0, 0, 0)), seed=1)
    ideal = RGBDCamera(noise=None).scaled(320, 240).render(bodies, look_at((0.3, -0.3, 0.6), (0, 0, 0)))
    on_cube = ideal.labels == 1
    assert np.isnan(frame.depth[on_cube]).mean() > 0.5  # dark: mostly missing
    floor = ideal.labels == 0
    assert np.isnan(frame.depth[floor]).mean() < 0.05
    # the floor right around the cube silhouette (a depth edge) loses depth more often
    from scipy import ndimage

    ring = ndimage.binary_dilation(on_cube, iterations=1) & floor
    assert np.isnan(frame.depth[ring]).mean() > 0.3


def test_shiny_surfaces_lose_depth_near_head_on() -> None:
    cam = RGBDCamera().scaled(160, 120)
    matte = cam.render([Body(_plane(), shiny=0.0)], _top_view(0.7), seed=2).depth
    shiny = cam.render([Body(_plane(), shiny=1.0)], _top_view(0.7), seed=2).depth
    assert np.isnan(shiny).mean() > np.isnan(matte).mean() + 0.2


def test_same_seed_same_frame_other_seed_other_noise() -> None:
    cam = RGBDCamera().scaled(80, 60)
    bodies = [Body(_plane()), Body(_cube())]
    a = cam.render(bodies, look_at((0.4, 0.0, 0.5), (0, 0, 0)), seed=5)
    b = cam.render(bodies, look_at((0.4, 0.0, 0.5), (0, 0, 0)), seed=5)
    c = cam.render(bodies, look_at((0.4, 0.0, 0.5), (0, 0, 0)), seed=6)
    assert np.array_equal(a.depth, b.depth, equal_nan=True) and np.array_equal(a.color, b.color)
    assert not np.array_equal(a.depth, c.depth, equal_nan=True)


def test_organized_cloud_has_kinect_shape_and_nans() -> None:
    frame = RGBDCamera().render([Body(_plane()), Body(_cube())], look_at((0.4, 0.0, 0.5), (0, 0, 0)))
    cloud = frame.cloud()
    assert cloud.shape == (KINECT_V1.height, KINECT_V1.width, 6)
    assert np.isnan(cloud[..., 2]).any() and np.isfinite(cloud[..., 2]).mean() > 0.8


def test_render_rejects_empty_scene_and_degenerate_look_at() -> None:
    with pytest.raises(InputError):
        RGBDCamera().render([], np.eye(4))
    with pytest.raises(InputError):
        look_at((0, 0, 0), (0, 0, 0))


def test_frame_written_as_depth_folder_reads_back_as_the_same_cloud(tmp_path) -> None:
    from perception.io import read_cloud

    frame = RGBDCamera().scaled(160, 120).render([Body(_plane()), Body(_cube())], look_at((0.4, 0.0, 0.5), (0, 0, 0)), seed=2)
    back = read_cloud(frame.write(tmp_path / "f"))
    ref = frame.cloud()
    assert back.shape == ref.shape
    assert np.array_equal(np.isnan(back[..., 2]), np.isnan(ref[..., 2]))
    ok = np.isfinite(ref[..., 2])
    assert np.abs(back[ok][:, 2] - ref[ok][:, 2]).max() <= 0.0005 + 1e-9  # mm rounding
    assert np.allclose(back[ok][:, 3:], ref[ok][:, 3:])


def test_projector_shadow_removes_a_band_beside_a_tall_object_only() -> None:
    from dataclasses import replace

    base = RGBDCamera().scaled(320, 240)
    shadow = replace(base, noise=replace(DepthErrorModel(), projector_shadow=True))
    bodies = [Body(_plane(color=(0.8, 0.7, 0.6))), Body(_cube(size=0.1, color=(0.6, 0.6, 0.6)))]
    T = _top_view(0.7)
    a = base.render(bodies, T, seed=4).depth
    b = shadow.render(bodies, T, seed=4).depth
    extra = np.isnan(b) & ~np.isnan(a)
    assert extra.sum() > 50  # a visible shadow band ...
    ideal = RGBDCamera(noise=None).scaled(320, 240).render(bodies, T)
    assert not (extra & (ideal.labels == 1)).any()  # ... on the floor, never on the cube's top
    cols = np.nonzero(extra.any(axis=0))[0]
    cube_cols = np.nonzero((ideal.labels == 1).any(axis=0))[0]
    # the projector sits at -x (image left): the shadow falls on the right (+u) of the cube
    assert cols.min() >= cube_cols.max() - 2
    # band width ~ f_ir * b * (1/z_top - 1/z_floor) ~ 580 * 0.075 * (1/0.6 - 1/0.7) / 2 px at half resolution
    assert 2 <= len(cols) <= 12
