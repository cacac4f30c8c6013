"""Support surfaces of a scene: the desk, then a turntable's top, found as planes by seeded
RANSAC, and the points that stand on them (over a support's footprint, or joined to points
over it). A plane counts as a support only when it is large, parallel to the first one and
hides what lies beneath it; the last one found is what detections must not sink into.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage
from scipy.spatial import ConvexHull, Delaunay, QhullError, cKDTree

#: A further support surface (the turntable's top on the desk) is parallel to the first
#: within 3 degrees; a plane through several objects' tops tilts more (6.8 deg, measured).
SUPPORT_PARALLEL = math.cos(math.radians(3.0))
#: Beneath a support's footprint lie at most this many times the points standing on it (plus
#: a twentieth of its own points): a turntable alone, its rim all round, outnumbers a screw.
SUPPORT_HIDES = 3.0
#: ...and beneath a further support (one standing on the first: a turntable's top, or an
#: object's flat top, whose own walls lie beneath it) at most this many: the rig's turntable
#: top 0.02-0.26 (1.9 with only a nut on it, within the twentieth), the lid of a biscuit tin
#: in real Kinect scenes 2.0-3.4 (taken as a support, it dropped the tin and much beside it).
FURTHER_SUPPORT_HIDES = 1.0
#: Points beyond a support's footprint stay with an object on it when they are joined to
#: it in steps of at most this (m).
OVERHANG_STEP = 0.006


def above_support(
    pts: np.ndarray, seed: int, dist: float = 0.006, min_support_m: float = 0.15,
    viewpoint: np.ndarray | None = None,
) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray] | None]:
    """Mask of the points standing on the support surface(s): desk, then turntable top.

    Also returns the last support found as (point, unit normal towards the objects), or None.

    Repeatedly fits the dominant plane (seeded RANSAC), keeps the points on its occupied side
    that project onto the plane's own footprint, and stops when no plane holds a quarter of
    what is left. A support surface spans at least `min_support_m` in one connected patch
    (the turntable is 0.32 m across, 0.2 m of it seen past a drill standing on it; an
    object's face at most 0.07 m; a plane through the tops of a saw's handle and two blocks
    spans 0.17 m in three patches, its largest 0.075 m); all points are kept when there is
    none (an object-only cloud).
    """
    rng = np.random.default_rng(seed)
    keep = np.ones(len(pts), dtype=bool)
    normal: np.ndarray | None = None
    support: tuple[np.ndarray, np.ndarray] | None = None
    for _ in range(3):
        idx = np.flatnonzero(keep)
        if len(idx) < 50:
            break
        plane = _fit_plane(pts[idx], rng, dist)
        if plane is None:
            break
        c, nrm, inl = plane
        further = normal is not None  # a support standing on the first one
        if normal is not None and abs(float(nrm @ normal)) < SUPPORT_PARALLEL:
            break  # a wall or an object's face, not another support surface
        if _span(_largest_patch(pts[idx][inl], c, nrm), nrm) < min_support_m:
            break  # an object's flat face (a board's top), not a table or turntable
        normal = nrm
        signed = (pts[idx] - c) @ nrm
        over = _over_footprint(pts[idx], pts[idx][inl], c, nrm)
        up = (signed > dist) & over
        down = (signed < -dist) & over
        # The objects stand on the sensor's side of a support; without a viewpoint, on the
        # side with more points (the turntable's rim below its top can outnumber a screw).
        upward = float((viewpoint - c) @ nrm) > 0 if viewpoint is not None else up.sum() >= down.sum()
        near, far = (up, down) if upward else (down, up)
        # A support hides what lies beneath it: little more than its rim is seen there. A
        # plane through the tops of a hammer and two blocks has their sides beneath it, and
        # a biscuit tin's lid its wall and the objects beside it.
        hides = FURTHER_SUPPORT_HIDES if further else SUPPORT_HIDES
        if viewpoint is not None and far.sum() > hides * near.sum() + 0.05 * inl.sum():
            break
        # What stands out beyond the support's edge belongs to an object on it when it is
        # connected to the object (a saw's handle past the turntable's rim).
        side = signed > dist if upward else signed < -dist
        near = near | _attached(pts[idx], side & ~over, near, OVERHANG_STEP)
        keep[:] = False
        keep[idx[near]] = True
        support = (c, nrm if upward else -nrm)
    return keep, support


def _attached(pts: np.ndarray, loose: np.ndarray, anchored: np.ndarray, step: float) -> np.ndarray:
    """Mask of the `loose` points joined to an `anchored` one by a chain of steps <= `step` (m)."""
    out = np.zeros(len(pts), dtype=bool)
    cand = np.flatnonzero(loose)
    if not len(cand) or not anchored.any():
        return out
    d, _ = cKDTree(pts[anchored]).query(pts[cand], k=1, distance_upper_bound=step)
    frontier = np.flatnonzero(np.isfinite(d))
    if not len(frontier):
        return out
    tree = cKDTree(pts[cand])
    reached = np.zeros(len(cand), dtype=bool)
    reached[frontier] = True
    while len(frontier):
        nb = tree.query_ball_point(pts[cand[frontier]], step)
        new = np.unique(np.concatenate([np.asarray(n, dtype=np.int64) for n in nb]))
        new = new[~reached[new]]
        reached[new] = True
        frontier = new
    out[cand[reached]] = True
    return out


def plane_axes(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the plane with unit normal `n` (with n, a right-handed frame)."""
    a = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    return a, np.cross(n, a)


def _largest_patch(plane_pts: np.ndarray, c: np.ndarray, n: np.ndarray, cell: float = 0.01) -> np.ndarray:
    """The plane points of its largest connected patch (occupied `cell` grid, gaps of a cell closed)."""
    a, b = plane_axes(n)
    q = plane_pts - c
    uv = np.floor(np.stack([q @ a, q @ b], axis=1) / cell).astype(np.int64)
    uv -= uv.min(0)
    grid = np.zeros(tuple(uv.max(0) + 1), dtype=bool)
    grid[uv[:, 0], uv[:, 1]] = True
    labels, k = ndimage.label(grid | ndimage.binary_closing(grid, iterations=1))
    if k <= 1:
        return plane_pts
    of_pt = labels[uv[:, 0], uv[:, 1]]
    return plane_pts[of_pt == int(np.argmax(np.bincount(of_pt)[1:])) + 1]


def _span(plane_pts: np.ndarray, n: np.ndarray) -> float:
    """Smaller of the plane points' two in-plane extents (5-95 percentile), m."""
    a, b = plane_axes(n)
    ext = [float(np.subtract(*np.percentile(plane_pts @ v, [95, 5]))) for v in (a, b)]
    return min(ext)


def _fit_plane(
    pts: np.ndarray, rng: np.random.Generator, dist: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(centroid, unit normal, inlier mask) of the dominant plane, or None (< 25% inliers)."""
    # 5000 points score the candidate planes as well as 20000 (the winner is refitted on
    # all its inliers below) at a quarter of the time.
    sub = pts[rng.choice(len(pts), size=min(len(pts), 5000), replace=False)]
    tri = sub[rng.integers(0, len(sub), size=(1024, 3))]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    ln = np.linalg.norm(nrm, axis=1)
    ok = ln > 1e-12
    if not ok.any():
        return None
    nrm, tri = nrm[ok] / ln[ok, None], tri[ok]
    dd = -np.einsum("ij,ij->i", nrm, tri[:, 0])
    counts = np.concatenate(
        [(np.abs(sub @ nrm[i : i + 128].T + dd[i : i + 128]) < dist).sum(0) for i in range(0, len(nrm), 128)]
    )
    k = int(np.argmax(counts))
    if counts[k] < 0.25 * len(sub):
        return None
    inl = np.abs(pts @ nrm[k] + dd[k]) < dist
    c = pts[inl].mean(0)
    _, _, vt = np.linalg.svd(pts[inl][:: max(1, int(inl.sum()) // 5000)] - c, full_matrices=False)
    n = vt[2] / np.linalg.norm(vt[2])
    return c, n, np.abs((pts - c) @ n) < dist


def _over_footprint(
    pts: np.ndarray, plane_pts: np.ndarray, c: np.ndarray, n: np.ndarray, cell: float = 0.01
) -> np.ndarray:
    """Mask of points whose projection onto the plane falls on a cell the plane occupies."""
    a, b = plane_axes(n)

    def cells(p: np.ndarray) -> np.ndarray:
        q = p - c
        return np.floor(np.stack([q @ a, q @ b], axis=1) / cell).astype(np.int64)

    occ = cells(plane_pts)
    lo = occ.min(0) - 1
    shape = occ.max(0) - lo + 2
    grid = np.zeros(tuple(shape), dtype=bool)
    grid[occ[:, 0] - lo[0], occ[:, 1] - lo[1]] = True
    # Close small gaps (objects hide the plane under them; missing depth leaves holes), and
    # take the convex hull: a big object near the turntable's edge hides a bay of the plane
    # open to the outside, which hole filling leaves empty (it dropped half a wood planer).
    grid = ndimage.binary_fill_holes(ndimage.binary_closing(grid, iterations=3)) | _hull_cells(grid)
    q = cells(pts) - lo
    inside = (q >= 0).all(1) & (q < shape).all(1)
    out = np.zeros(len(pts), dtype=bool)
    out[inside] = grid[q[inside, 0], q[inside, 1]]
    return out


def _hull_cells(grid: np.ndarray) -> np.ndarray:
    """The cells of a 2-D grid inside the convex hull of its occupied cells."""
    occ = np.argwhere(grid)
    if len(occ) < 3:
        return grid.copy()
    try:
        hull = Delaunay(occ[ConvexHull(occ).vertices])
    except QhullError:  # collinear cells: no area to fill
        return grid.copy()
    cells = np.argwhere(np.ones_like(grid))
    inside = hull.find_simplex(cells) >= 0
    return inside.reshape(grid.shape)
