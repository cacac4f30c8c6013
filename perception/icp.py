"""Point-to-plane ICP and what its callers share: strided subsamples, stopping tolerances,
fitness against a k-d tree. The ICP loop itself is compiled (`perception.kdtree.icp_kernel`):
bit-for-bit deterministic, no thread-order float sums.
"""

from __future__ import annotations

from typing import TypedDict

import numpy as np
import open3d as o3d

from perception.kdtree import KDTree, LazyNormals, icp_kernel


def subsample(pts: np.ndarray, n: int) -> np.ndarray:
    """At most n points, evenly strided (deterministic)."""
    return pts if len(pts) <= n else pts[strided(len(pts), n)]


def strided(total: int, n: int) -> np.ndarray:
    """The rows `subsample` keeps of `total`."""
    return np.arange(total) if total <= n else np.linspace(0, total - 1, n).astype(int)


def icp_point_to_plane(
    src: np.ndarray,
    tgt: np.ndarray,
    normals: np.ndarray | LazyNormals,
    tree: KDTree,
    init: np.ndarray,
    max_dist: float,
    iters: int,
    *,
    tol_t: float = 5e-6,
    tol_r: float = 5e-5,
) -> np.ndarray:
    """Point-to-plane ICP (linearised, Low 2004), compiled: bit-for-bit deterministic.

    src (N,3), tgt (M,3) with unit normals (M,3) (or a `LazyNormals` of tgt: each normal
    estimated when first matched), a k-d tree of tgt; returns the 4x4 pose.
    Stops after `iters` steps or once a step turns less than `tol_r` (rad) and shifts less
    than `tol_t` (m), or on a two-cycle. Linearised about the matched points' centroid: in
    camera-frame clouds (far from the origin) the rotation and translation columns are
    nearly collinear otherwise, and ICP diverged.
    """
    f64 = np.float64
    tgt = np.ascontiguousarray(tgt, f64)
    if isinstance(normals, LazyNormals):
        if len(normals.known) != len(tgt):
            raise ValueError(f"LazyNormals of {len(normals.known)} points for a target of {len(tgt)}")
        nrm, known, radius, nn = normals.normals, normals.known, normals.radius, normals.max_nn
    else:
        nrm, known, radius, nn = np.ascontiguousarray(normals, f64), np.ones(len(tgt), np.bool_), 0.0, 3
    return icp_kernel(
        np.ascontiguousarray(src, f64), tgt, nrm, known, radius, nn,
        *tree.arrays, np.array(init, dtype=f64), float(max_dist), int(iters), float(tol_t), float(tol_r),
    )


def evaluate(
    src: o3d.geometry.PointCloud, tgt_tree: KDTree, transform: np.ndarray, dist: float
) -> tuple[float, float]:
    """(fitness, inlier rmse in m) of `src` moved by `transform` against a target k-d tree."""
    pts = np.asarray(src.points) @ transform[:3, :3].T + transform[:3, 3]
    d, _ = tgt_tree.query(pts, k=1, distance_upper_bound=dist)
    inl = np.isfinite(d)
    if not inl.any():
        return 0.0, float("inf")
    return float(inl.mean()), float(np.sqrt(np.mean(d[inl] ** 2)))


# ----------------------------------------------------------------------------- public entry


def reach(pts: np.ndarray, voxel: float) -> float:
    """Largest distance (m) of a point from the centroid (at least a voxel)."""
    return max(float(np.linalg.norm(pts - pts.mean(axis=0), axis=1).max()), voxel)


class Tolerance(TypedDict):
    tol_t: float
    tol_r: float


def tolerance(pts: np.ndarray, voxel: float, share: float) -> Tolerance:
    """ICP stopping tolerances under which a step moves no point of `pts` by more than
    about `share` of a voxel."""
    return {"tol_t": share * voxel, "tol_r": share * voxel / reach(pts, voxel)}
