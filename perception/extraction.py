"""Template extraction (paper 3.2): distance filter, support-plane fit, points above it, clusters.

Works on any cloud in the sensor frame: real PCD/PLY recordings as well as
the simulated rig. The support plane is the turntable top (or the table): fitted by RANSAC
when not given, or given by the rig's calibration (the paper: "the plane function of the
turntable corresponds to the camera pose").
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d

from domains.errors import CloudError
from perception.clouds import Cloud, as_points


@dataclass(frozen=True)
class Plane:
    """The plane n.x + d = 0 with unit normal ``n`` pointing towards the sensor (the "up" side)."""

    normal: np.ndarray
    d: float

    def height(self, xyz: np.ndarray) -> np.ndarray:
        """Signed distance (m) of (N,3) points above the plane."""
        return xyz @ self.normal + self.d

    @classmethod
    def from_pose(cls, T_sensor_support: np.ndarray) -> Plane:
        """The z = 0 plane of a support frame (e.g. the turntable top) given in the sensor frame."""
        n = np.asarray(T_sensor_support, dtype=np.float64)[:3, 2]
        p = np.asarray(T_sensor_support, dtype=np.float64)[:3, 3]
        return cls(normal=n / np.linalg.norm(n), d=float(-n @ p / np.linalg.norm(n)))


def fit_plane(
    xyz: np.ndarray, *, threshold: float = 0.005, viewpoint: np.ndarray | None = None, seed: int = 0,
    iterations: int = 1000,
) -> tuple[Plane, np.ndarray]:
    """RANSAC plane fit of (N,3) points -> (plane oriented towards ``viewpoint``, inlier mask)."""
    if xyz.shape[0] < 3:
        raise CloudError(f"a plane needs at least 3 points; got {xyz.shape[0]}")
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    o3d.utility.random.seed(int(seed) % (2**31))  # open3d's RANSAC draws from its global generator
    model, inliers = pcd.segment_plane(distance_threshold=threshold, ransac_n=3, num_iterations=iterations)
    a, b, c, d = (float(v) for v in model)
    n = np.array([a, b, c])
    norm = np.linalg.norm(n)
    if norm < 1e-12:
        raise CloudError("plane fit failed (degenerate points)")
    n, d = n / norm, float(d / norm)
    mask = np.zeros(xyz.shape[0], dtype=bool)
    mask[np.asarray(inliers, dtype=np.int64)] = True
    # least-squares refinement on the inliers: RANSAC's 3-point model is noisy
    pts = xyz[mask]
    if pts.shape[0] >= 3:
        centre = pts.mean(axis=0)
        _, _, vt = np.linalg.svd(pts - centre, full_matrices=False)
        n2 = vt[2] if vt[2] @ n >= 0 else -vt[2]
        n, d = n2, float(-n2 @ centre)
    vp = np.zeros(3) if viewpoint is None else np.asarray(viewpoint, dtype=np.float64)
    if n @ vp + d < 0:
        n, d = -n, -d
    return Plane(normal=n, d=d), mask


def extract_objects(
    cloud: Cloud,
    *,
    max_distance: float = 1.5,
    plane_threshold: float = 0.006,
    min_points: int = 100,
    plane: Plane | None = None,
    min_height: float | None = None,
    max_height: float = 0.5,
    region_center: np.ndarray | None = None,
    region_radius: float | None = None,
    cluster_eps: float | None = None,
    viewpoint: np.ndarray | None = None,
    seed: int = 0,
) -> list[np.ndarray]:
    """Objects standing on the support plane -> list of (N,3|6) clouds, largest first.

    max_distance: points farther than this (m) from ``viewpoint`` (default the sensor origin)
    are dropped first; plane_threshold: RANSAC inlier distance (m); min_points: smaller
    clusters are noise; plane: the support plane if known (else fitted); min_height: points
    must be this far above the plane (default 1.5 * plane_threshold); region_center/radius:
    keep only points whose foot on the plane lies within ``region_radius`` of
    ``region_center`` (the turntable); cluster_eps: DBSCAN radius (default from the density).
    """
    xyz, rgb = as_points(cloud)
    vp = np.zeros(3) if viewpoint is None else np.asarray(viewpoint, dtype=np.float64)
    near = np.linalg.norm(xyz - vp, axis=1) <= max_distance
    xyz = xyz[near]
    rgb = rgb[near] if rgb is not None else None
    if xyz.shape[0] < 3:
        return []
    if plane is None:
        sample = xyz
        if xyz.shape[0] > 60_000:  # RANSAC on a subsample: same plane, a fraction of the time
            idx = np.random.default_rng(seed).choice(xyz.shape[0], 60_000, replace=False)
            sample = xyz[idx]
        plane, _ = fit_plane(sample, threshold=plane_threshold, viewpoint=vp, seed=seed)
    h = plane.height(xyz)
    lo = 1.5 * plane_threshold if min_height is None else min_height
    keep = (h > lo) & (h < max_height)
    if region_radius is not None:
        c = np.zeros(3) if region_center is None else np.asarray(region_center, dtype=np.float64)
        foot = xyz - np.outer(h, plane.normal)
        c_foot = c - (c @ plane.normal + plane.d) * plane.normal
        keep &= np.linalg.norm(foot - c_foot, axis=1) <= region_radius
    xyz = xyz[keep]
    rgb = rgb[keep] if rgb is not None else None
    if xyz.shape[0] < min_points:
        return []
    labels = cluster(xyz, eps=cluster_eps, min_points=min(10, min_points))
    out = []
    for lab in np.unique(labels):
        if lab < 0:
            continue
        m = labels == lab
        if m.sum() < min_points:
            continue
        out.append(xyz[m] if rgb is None else np.hstack([xyz[m], rgb[m]]))
    out.sort(key=len, reverse=True)
    return out


#: Above this many points, clustering runs on voxel representatives (DBSCAN is superlinear).
MAX_CLUSTER_POINTS = 100_000


def cluster(xyz: np.ndarray, *, eps: float | None = None, min_points: int = 10) -> np.ndarray:
    """Euclidean clustering (DBSCAN) of (N,3) points -> label per point (-1 = noise).

    Without ``eps`` the radius is 4 times the median nearest-neighbour spacing (at least 5 mm).
    Large inputs are clustered through voxel representatives, each point taking its voxel's label.
    """
    if xyz.shape[0] == 0:
        return np.zeros(0, dtype=np.int64)
    if xyz.shape[0] > MAX_CLUSTER_POINTS:
        size = 0.002
        while True:
            cells = np.floor((xyz - xyz.min(axis=0)) / size).astype(np.int64)
            dims = cells.max(axis=0) + 1
            keys = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]  # one int64 per voxel
            _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
            if counts.size <= MAX_CLUSTER_POINTS:
                break
            size *= 1.5
        inverse = inverse.ravel()
        reps = np.zeros((counts.size, 3))
        np.add.at(reps, inverse, xyz)
        reps /= counts[:, None]
        # a given radius below the voxel's reach would split what is connected at full density
        rep_eps = None if eps is None else max(eps, 2.0 * size)
        return cluster(reps, eps=rep_eps, min_points=min(3, min_points))[inverse]
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    if eps is None:
        nn = np.asarray(pcd.compute_nearest_neighbor_distance())
        eps = max(0.005, 4.0 * float(np.median(nn))) if nn.size else 0.01
    return np.asarray(pcd.cluster_dbscan(eps=eps, min_points=min_points, print_progress=False), dtype=np.int64)
