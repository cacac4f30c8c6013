"""Compile (or load from numba's cache) every compiled kernel once, e.g. at install time.

The first call of a numba kernel after an install compiles it (~20 s in all here); `setup.sh`
runs `python -m perception.compiled` so that cost falls on the set-up, not on the first
registration of a demo or of each test worker.
"""

from __future__ import annotations

import numpy as np

from perception.consensus import count_inliers, edge_filter
from perception.descriptor_match import nearest_descriptors
from perception.icp import icp_kernel, pose_gap
from perception.kdtree import KDTree, bounds, estimate_normals, voxel_cells


def warm_up() -> None:
    """Call each kernel once on a tiny input (the same signatures as in use: float64/int64)."""
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(64, 3))
    tree = KDTree(pts)
    tree.query(pts[:4])
    tree.query(pts[:4], distance_upper_bound=0.5)
    tree.nearest_other(np.arange(4))
    tree.count_within(pts[:4], 0.5, 4)
    tree.spread_within(pts[:4], 0.5)
    normals = estimate_normals(tree, 1.0, 10)
    icp_kernel(pts, pts, normals, np.ones(64, np.bool_), 0.0, 30, *tree.arrays, np.eye(4), 0.5, 2, 1e-6, 1e-6)
    count_inliers(np.eye(4)[None].repeat(2, axis=0), pts, pts, 0.1)
    edge_filter(np.hstack([pts, pts]), rng.integers(0, 64, size=(5, 3)), 0.01)
    bounds(pts)
    pose_gap(np.eye(4), np.eye(4), np.ones(4))
    voxel_cells(pts, 0.5)
    nearest_descriptors(rng.random((8, 33)), rng.random((20, 33)), 3, 1)


if __name__ == "__main__":
    warm_up()
