"""Turntable 3D modelling (paper 3.4): fuse views taken at known turntable angles into one model.

Each view's points are mapped into the turntable top-surface frame (the model frame) with the
known angle, then refined by point-to-plane ICP against the model built so far (motor angles
and the calibration are never exact on a real rig), merged and voxel-downsampled.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np
import open3d as o3d

from domains.errors import CloudError
from perception.clouds import Cloud, as_points, transform_points, voxel_down
from perception.kdtree import KDTree


def _rot_z(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    return T


def _pcd(xyz: np.ndarray, rgb: np.ndarray | None) -> o3d.geometry.PointCloud:
    p = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    if rgb is not None:
        p.colors = o3d.utility.Vector3dVector(rgb)
    return p


def fuse_views(
    views: Sequence[Cloud],
    angles: Sequence[float] | np.ndarray,
    T_cam_turntable: np.ndarray,
    *,
    refine_icp: bool = True,
    voxel: float = 0.0015,
    icp_distance: float = 0.006,
    max_correction_deg: float = 6.0,
) -> np.ndarray:
    """Fuse object views into one model cloud in the turntable frame -> (N,3|6) array.

    views: object clouds in the camera frame (e.g. from ``extract_objects``); angles: turntable
    angle of each view (rad, counter-clockwise about the turntable z); T_cam_turntable: the
    turntable top-surface frame at angle 0 in the camera frame. ICP corrections larger than
    ``max_correction_m`` / ``max_correction_deg`` are refused (the known angle is kept).
    """
    if len(views) == 0:
        raise CloudError("fuse_views: no views given")
    if len(views) != len(angles):
        raise CloudError(f"fuse_views: {len(views)} views but {len(angles)} angles")
    T0 = np.asarray(T_cam_turntable, dtype=np.float64)
    if T0.shape != (4, 4):
        raise CloudError(f"T_cam_turntable must be 4x4; got {T0.shape}")
    parts: list[tuple[np.ndarray, np.ndarray | None]] = []
    colours = True
    for view, angle in zip(views, angles, strict=True):
        xyz, rgb = as_points(view)
        T_model_cam = np.linalg.inv(T0 @ _rot_z(float(angle)))
        parts.append((transform_points(xyz, T_model_cam), rgb))
        colours &= rgb is not None
    if not colours:
        parts = [(x, None) for x, _ in parts]

    if refine_icp and len(parts) > 1:
        parts = _refine(parts, voxel, icp_distance, np.deg2rad(max_correction_deg))
    xyz = np.vstack([x for x, _ in parts])
    rgb = np.vstack([c for _, c in parts]) if colours else None  # type: ignore[misc]
    model = _pcd(xyz, rgb)
    if voxel > 0:
        model = voxel_down(model, voxel)
    out = np.asarray(model.points)
    if colours:
        out = np.hstack([out, np.asarray(model.colors)])
    return out


def _axis_icp(src: np.ndarray, target: np.ndarray, tree: KDTree, dist: float, max_r: float) -> float:
    """Best rotation (rad) about the turntable axis aligning ``src`` to the tree's points.

    A coarse search over +-max_r, then ICP restricted to that one degree of freedom (closed
    form 2-D Procrustes about the axis); the cost is the mean truncated nearest distance.
    """

    def cost(a: float) -> float:
        d, _ = tree.query(transform_points(src, _rot_z(a)), distance_upper_bound=dist)
        return float(np.mean(np.minimum(d, dist)))

    grid = np.linspace(-max_r, max_r, 2 * int(np.ceil(np.rad2deg(max_r) / 1.0)) + 1)
    best = float(grid[int(np.argmin([cost(a) for a in grid]))])
    for _ in range(20):
        moved = transform_points(src, _rot_z(best))
        d, idx = tree.query(moved, distance_upper_bound=dist)
        ok = np.isfinite(d)
        if ok.sum() < 10:
            break
        s, t = moved[ok], target[idx[ok]]
        step = float(np.arctan2(np.sum(s[:, 0] * t[:, 1] - s[:, 1] * t[:, 0]), np.sum(s[:, 0] * t[:, 0] + s[:, 1] * t[:, 1])))
        best += step
        if abs(step) < 1e-5:
            break
    return best if abs(best) <= max_r and cost(best) <= cost(0.0) else 0.0


def _refine(
    parts: list[tuple[np.ndarray, np.ndarray | None]], voxel: float, dist: float, max_r: float
) -> list[tuple[np.ndarray, np.ndarray | None]]:
    """Correct each view's turntable angle against all other views (view 0 fixed), three sweeps."""
    placed = list(parts)
    # the angle is estimated on a coarser copy (3 mm voxels, at most 2000 points per view):
    # the same answer as on all points, at a fraction of the KD-tree queries
    rng = np.random.default_rng(0)
    small = []
    for x, _ in placed:
        pts = np.asarray(voxel_down(_pcd(x, None), max(voxel, 0.003)).points)
        if len(pts) > 2000:
            pts = pts[rng.choice(len(pts), 2000, replace=False)]
        small.append(pts)
    for _ in range(3):
        for i in range(1, len(placed)):
            others = [small[j] for j in range(len(placed)) if j != i]
            target = np.vstack(others)
            if len(target) < 20 or len(small[i]) < 20:
                continue
            # the compiled tree answers as scipy's cKDTree (k=1), at a fraction of the time
            a = _axis_icp(small[i], target, KDTree(target), dist, max_r)
            if a != 0.0:
                R = _rot_z(a)
                placed[i] = (transform_points(placed[i][0], R), placed[i][1])
                small[i] = transform_points(small[i], R)
    return placed


def demo_views(demo: str | os.PathLike[str], object_id: str) -> tuple[list[np.ndarray], np.ndarray, np.ndarray]:
    """The turntable views of ``object_id`` in a demonstration folder -> (views, angles (rad), T_cam_turntable).

    The views and their angles are the ones ``meta.json`` lists (``perception.demofolder``).
    """
    from perception.demofolder import read_folder

    folder = read_folder(demo)
    views = folder.views(object_id)
    if not views:
        raise CloudError(f"{folder.path}: no turntable views of '{object_id}'; known: {', '.join(folder.objects) or 'none'}")
    angles = np.array([float(v.angle_rad) for v in views])
    return folder.load_views(object_id), angles, folder.meta.camera.T_cam_turntable


def fuse_demo_views(demo: str | os.PathLike[str], object_id: str, *, refine_icp: bool = True, voxel: float = 0.0015) -> np.ndarray:
    """The 3D model (turntable frame) of ``object_id`` fused from a demonstration folder's turntable views."""
    views, angles, T0 = demo_views(demo, object_id)
    return fuse_views(views, angles, T0, refine_icp=refine_icp, voxel=voxel)
