"""The motor-driven turntable of the PAD rig with the 6-marker frame of the paper's Fig. 8.

The turntable's top-surface frame ("top", z up, origin on the rotation axis) is the model
frame of every scanned object. The Kinect looks 45 degrees down at the top-surface centre.
World frame: the desk surface, z up; the turntable stands on the desk.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import open3d as o3d

from domains.errors import InputError
from perception.demofolder import RigCamera, RigTurntable
from perception.sim.camera import Body, RGBDCamera, RGBDFrame, look_at


def rot_z(angle: float) -> np.ndarray:
    """4x4 rotation about z by ``angle`` (rad)."""
    c, s = np.cos(angle), np.sin(angle)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def _box(size: Sequence[float], center: Sequence[float], color: Sequence[float]) -> o3d.geometry.TriangleMesh:
    m = o3d.geometry.TriangleMesh.create_box(width=size[0], height=size[1], depth=size[2])
    m.translate(np.asarray(center) - np.asarray(size) / 2.0)
    m.paint_uniform_color(color)
    return m


@dataclass(frozen=True)
class Turntable:
    """Geometry of the rig; lengths in metres, angles in degrees only where named so."""

    radius_m: float = 0.16
    height_m: float = 0.04  # top surface above the desk
    marker_size_m: float = 0.04
    marker_ring_m: float = 0.135  # markers sit on this radius, 60 degrees apart
    camera_distance_m: float = 0.7  # camera centre to top-surface centre
    #: Where the camera stands in scanning mode (`scanning()`): 3D models of the parts and of
    #: the assembled parts. Closer than for recognition because the assembly state hangs on
    #: millimetre features (a screw's 3 mm slot); the Kinect v1's near mode reaches 0.4 m.
    scan_distance_m: float = 0.5
    camera_elevation_deg: float = 45.0
    camera_azimuth_deg: float = -90.0  # camera stands on the -y side of the turntable
    color: tuple[float, float, float] = (0.55, 0.55, 0.52)
    desk_color: tuple[float, float, float] = (0.62, 0.50, 0.36)
    camera: RGBDCamera = field(default_factory=RGBDCamera)

    @property
    def T_world_top(self) -> np.ndarray:
        """Pose of the top-surface frame at angle 0 in the world (desk) frame."""
        T = np.eye(4)
        T[2, 3] = self.height_m
        return T

    def scanning(self) -> Turntable:
        """The rig in scanning (3D modelling) mode: the camera at ``scan_distance_m``, 45 deg down."""
        return replace(self, camera_distance_m=self.scan_distance_m)

    def T_world_cam(self) -> np.ndarray:
        """Camera pose: 45 degrees down at the top-surface centre from ``camera_distance_m``."""
        el, az = np.deg2rad(self.camera_elevation_deg), np.deg2rad(self.camera_azimuth_deg)
        centre = self.T_world_top[:3, 3]
        eye = centre + self.camera_distance_m * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        return look_at(eye, centre, up=(0.0, 0.0, 1.0))

    def T_cam_top(self, angle: float = 0.0) -> np.ndarray:
        """Pose of the top-surface frame rotated by ``angle`` (rad) in the camera frame."""
        return np.linalg.inv(self.T_world_cam()) @ self.T_world_top @ rot_z(angle)

    def marker_poses(self) -> list[np.ndarray]:
        """The six marker frames in the top-surface frame (Fig. 8), 60 degrees apart on a ring."""
        out = []
        for k in range(6):
            a = k * np.pi / 3.0
            T = rot_z(a)
            T[:3, 3] = [self.marker_ring_m * np.cos(a), self.marker_ring_m * np.sin(a), 0.0]
            out.append(T)
        return out

    def disk_mesh(self) -> o3d.geometry.TriangleMesh:
        """The rotating plate with its six black-and-white markers, in the top-surface frame."""
        return o3d.geometry.TriangleMesh(self._disk)

    @functools.cached_property
    def _disk(self) -> o3d.geometry.TriangleMesh:
        disk = o3d.geometry.TriangleMesh.create_cylinder(radius=self.radius_m, height=0.012, resolution=96)
        disk.translate((0.0, 0.0, -0.006))
        disk.paint_uniform_color(self.color)
        mesh = disk
        s = self.marker_size_m
        for T in self.marker_poses():
            # a white square with a black centre: printed marker, 0.5 mm proud of the plate
            white = _box((s, s, 0.0005), (0.0, 0.0, 0.00025), (0.95, 0.95, 0.95))
            black = _box((s * 0.6, s * 0.6, 0.0006), (0.0, 0.0, 0.0003), (0.03, 0.03, 0.03))
            for part in (white, black):
                part.transform(T)
                mesh += part
        return mesh

    def static_bodies(self) -> list[Body]:
        """Desk and turntable base (they do not rotate), in the world frame."""
        desk = _box((2.0, 2.0, 0.02), (0.0, 0.0, -0.01), self.desk_color)
        base = o3d.geometry.TriangleMesh.create_cylinder(radius=self.radius_m * 0.8, height=self.height_m - 0.012, resolution=64)
        base.translate((0.0, 0.0, (self.height_m - 0.012) / 2.0))
        base.paint_uniform_color((0.15, 0.15, 0.16))
        return [Body(desk, name="desk"), Body(base, name="turntable-base")]

    def bodies(self, objects: Sequence[Body], angle: float) -> list[Body]:
        """The whole rig at ``angle`` (rad): objects given in the top-surface frame are rotated with the plate."""
        T_world_top = self.T_world_top @ rot_z(angle)
        placed = [Body(b.mesh, T_world_top @ b.T_world_body, b.name, b.shiny) for b in objects]
        return [*placed, Body(self.disk_mesh(), T_world_top, name="turntable"), *self.static_bodies()]

    def view(self, objects: Sequence[Body], angle: float, *, seed: int = 0, camera: RGBDCamera | None = None) -> RGBDFrame:
        """One frame of ``objects`` (poses in the top-surface frame) at turntable ``angle`` (rad)."""
        cam = camera or self.camera
        return cam.render(self.bodies(objects, angle), self.T_world_cam(), seed=seed)

    def scan(
        self, objects: Sequence[Body], n_views: int, *, seed: int = 0, camera: RGBDCamera | None = None,
        start: float = 0.0,
    ) -> tuple[list[RGBDFrame], np.ndarray]:
        """``n_views`` frames at equally spaced known angles (rad) over a full turn; returns (frames, angles)."""
        angles = start + np.arange(n_views) * (2.0 * np.pi / max(n_views, 1))
        rng = np.random.default_rng(seed)
        seeds = rng.integers(0, 2**31 - 1, size=n_views)
        return [self.view(objects, float(a), seed=int(s), camera=camera) for a, s in zip(angles, seeds, strict=True)], angles

    def rig(self) -> tuple[RigCamera, RigTurntable]:
        """The rig's blocks of a demonstration folder's ``meta.json``: camera (intrinsics,
        extrinsics, distance) and turntable (marker frame, radius, markers)."""
        camera = RigCamera(
            model="kinect-v1-sim", intrinsics=self.camera.intrinsics, T_world_cam=self.T_world_cam(),
            T_cam_turntable=self.T_cam_top(0.0), elevation_deg=self.camera_elevation_deg,
            distance_m=self.camera_distance_m,
        )
        turntable = RigTurntable(
            T_world_turntable=self.T_world_top, radius_m=self.radius_m, marker_size_m=self.marker_size_m,
            markers=tuple(self.marker_poses()),
            rotation_axis="z of the turntable frame; angle positive counter-clockwise seen from above",
        )
        return camera, turntable

    def meta(self) -> dict[str, object]:
        """The rig's blocks of ``meta.json`` as JSON (``rig()``)."""
        camera, turntable = self.rig()
        return {"camera": camera.to_json(), "turntable": turntable.to_json()}


def object_views(
    turntable: Turntable, frames: Sequence[RGBDFrame], angles: Sequence[float] | np.ndarray, *, min_points: int = 30
) -> list[np.ndarray]:
    """Points above the turntable in each frame (camera frame, (N,6)), all clusters merged.

    Uses the rig's calibrated top-surface plane, as the paper does for a fixed camera pose.
    """
    from perception.extraction import Plane, extract_objects

    out = []
    for frame, angle in zip(frames, angles, strict=True):
        T = turntable.T_cam_top(float(angle))
        clusters = extract_objects(
            frame.cloud(), plane=Plane.from_pose(T), region_center=T[:3, 3],
            region_radius=turntable.radius_m, min_points=min_points, max_distance=2.0,
        )
        out.append(np.vstack(clusters) if clusters else np.zeros((0, 6)))
    return out


def scan_model(
    turntable: Turntable, objects: Sequence[Body], n_views: int, *, seed: int = 0,
    camera: RGBDCamera | None = None, refine_icp: bool = True, voxel: float = 0.0015,
) -> tuple[np.ndarray, list[np.ndarray], np.ndarray]:
    """Scan ``objects`` over a full turn and fuse -> (model (N,6) in the turntable frame, views, angles)."""
    from perception.modelling import fuse_views

    frames, angles = turntable.scan(objects, n_views, seed=seed, camera=camera)
    views = object_views(turntable, frames, angles)
    keep = [i for i, v in enumerate(views) if len(v) > 0]
    if not keep:
        raise InputError("scan: no object points above the turntable in any view")
    model = fuse_views([views[i] for i in keep], angles[keep], turntable.T_cam_top(0.0),
                       refine_icp=refine_icp, voxel=voxel)
    return model, views, angles
