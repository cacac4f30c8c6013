"""The turntable rig: camera 45 degrees down at 0.7 m, the 6-marker frame, known rotation angles."""

from __future__ import annotations

import numpy as np
import open3d as o3d

from perception.clouds import transform_points
from perception.sim.camera import Body, RGBDCamera
from perception.sim.turntable import Turntable, rot_z


def test_camera_looks_45_degrees_down_at_the_plate_centre_from_0_7_m() -> None:
    tt = Turntable()
    T = tt.T_cam_top(0.0)
    assert np.isclose(np.linalg.norm(T[:3, 3]), 0.7)
    assert np.allclose(T[:2, 3], 0.0, atol=1e-9)  # the centre is on the optical axis
    # angle between the optical axis (camera z) and the plate's up axis: 45 deg below horizontal
    cos = T[:3, 2] @ np.array([0.0, 0.0, 1.0])
    assert np.isclose(np.degrees(np.arccos(cos)), 135.0)


def test_scanning_mode_moves_the_camera_to_0_5_m_at_the_same_angle() -> None:
    tt = Turntable()
    scan = tt.scanning()
    T = scan.T_cam_top(0.0)
    assert np.isclose(np.linalg.norm(T[:3, 3]), 0.5) and np.isclose(tt.scan_distance_m, 0.5)
    assert np.allclose(T[:3, :3], tt.T_cam_top(0.0)[:3, :3])  # the same 45-degree view direction
    assert scan.meta()["camera"]["distance_m"] == 0.5  # type: ignore[index]


def test_six_markers_sixty_degrees_apart_on_the_plate() -> None:
    tt = Turntable()
    m = tt.marker_poses()
    assert len(m) == 6
    pos = np.array([T[:3, 3] for T in m])
    assert np.allclose(np.linalg.norm(pos[:, :2], axis=1), tt.marker_ring_m) and np.allclose(pos[:, 2], 0.0)
    ang = np.degrees(np.arctan2(pos[:, 1], pos[:, 0])) % 360
    assert np.allclose(np.diff(np.sort(ang)), 60.0)


def test_known_angle_maps_observed_points_back_onto_the_object() -> None:
    box = o3d.geometry.TriangleMesh.create_box(width=0.06, height=0.03, depth=0.04)
    box.translate((0.03, -0.015, 0.0))  # off the axis: x = 0.03..0.09 m in the plate frame
    box.paint_uniform_color((0.2, 0.7, 0.2))
    tt = Turntable(camera=RGBDCamera(noise=None).scaled(320, 240))
    for angle in (0.0, 1.0, 2.5):
        frame = tt.view([Body(box)], angle)
        pts = frame.cloud()[frame.labels == 0][:, :3]
        assert len(pts) > 100
        in_top = transform_points(pts, np.linalg.inv(tt.T_cam_top(angle)))
        assert in_top[:, 0].min() > 0.03 - 1e-4 and in_top[:, 0].max() < 0.09 + 1e-4
        assert in_top[:, 2].min() > -1e-4 and in_top[:, 2].max() < 0.04 + 1e-4


def test_scan_angles_cover_a_full_turn_and_rotate_the_plate() -> None:
    tt = Turntable(camera=RGBDCamera(noise=None).scaled(80, 60))
    frames, angles = tt.scan([], 4, start=0.1)
    assert np.allclose(angles, 0.1 + np.arange(4) * np.pi / 2)
    assert np.allclose(tt.T_cam_top(angles[1]), tt.T_cam_top(0.0) @ rot_z(angles[1]))
    assert len(frames) == 4
