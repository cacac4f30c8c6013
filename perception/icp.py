"""Point-to-plane ICP and what its callers share: strided subsamples, stopping tolerances,
fitness against a k-d tree. The ICP loop itself is compiled (`icp_kernel`, numba, no fast-math, sums
in a fixed order): bit-for-bit deterministic, no thread-order float sums.
"""

from __future__ import annotations

import math
from typing import TypedDict

import numba
import numpy as np
import open3d as o3d

from perception.kdtree import KDTree, LazyNormals, nearest_row, normal_at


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


@numba.njit(cache=True, nogil=True)
def _rotvec(wx: float, wy: float, wz: float) -> np.ndarray:
    """Rotation matrix of the rotation vector w (Rodrigues: c I + s [k]x + (1 - c) k k^T)."""
    r = np.zeros((3, 3))
    theta = math.sqrt(wx * wx + wy * wy + wz * wz)
    if theta < 1e-12:
        r[0, 0] = r[1, 1] = r[2, 2] = 1.0
        return r
    k0, k1, k2 = wx / theta, wy / theta, wz / theta
    c, s = math.cos(theta), math.sin(theta)
    v = 1.0 - c
    r[0, 0], r[0, 1], r[0, 2] = c + v * k0 * k0, v * k0 * k1 - s * k2, v * k0 * k2 + s * k1
    r[1, 0], r[1, 1], r[1, 2] = v * k1 * k0 + s * k2, c + v * k1 * k1, v * k1 * k2 - s * k0
    r[2, 0], r[2, 1], r[2, 2] = v * k2 * k0 - s * k1, v * k2 * k1 + s * k0, c + v * k2 * k2
    return r


@numba.njit(cache=True, nogil=True)
def _solve_spd(h: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, bool]:
    """x with h x = g for a symmetric positive definite h (Cholesky, in place); ok=False if
    h is not positive definite."""
    n = h.shape[0]
    for j in range(n):
        d = h[j, j]
        for k in range(j):
            d -= h[j, k] * h[j, k]
        if not d > 0.0:
            return g, False
        d = math.sqrt(d)
        h[j, j] = d
        for i in range(j + 1, n):
            v = h[i, j]
            for k in range(j):
                v -= h[i, k] * h[j, k]
            h[i, j] = v / d
    x = g.copy()
    for i in range(n):  # L y = g
        for k in range(i):
            x[i] -= h[i, k] * x[k]
        x[i] /= h[i, i]
    for i in range(n - 1, -1, -1):  # L^T x = y
        for k in range(i + 1, n):
            x[i] -= h[k, i] * x[k]
        x[i] /= h[i, i]
    return x, True


@numba.njit(cache=True, nogil=True)
def pose_gap(a: np.ndarray, b: np.ndarray, centre: np.ndarray) -> tuple[float, float]:
    """(rotation angle in rad, shift of `centre` (homogeneous, source frame) in m) from b to a."""
    s = 0.0
    for i in range(3):
        for j in range(3):
            s += a[i, j] * b[i, j]
    cos = max(-1.0, min(1.0, (s - 1.0) / 2.0))
    sh = 0.0
    for i in range(3):
        v = 0.0
        for j in range(4):
            v += (a[i, j] - b[i, j]) * centre[j]
        sh += v * v
    return math.acos(cos), math.sqrt(sh)


@numba.njit(cache=True, nogil=True)
def _correspond(
    src: np.ndarray, t: np.ndarray, normals: np.ndarray, known: np.ndarray, nr2: float, normal_nn: int,
    data: np.ndarray, perm: np.ndarray, lo: np.ndarray, hi: np.ndarray, dim: np.ndarray,
    split: np.ndarray, left: np.ndarray, b2: float, guess: np.ndarray, moved: np.ndarray,
    match: np.ndarray, stack_node: np.ndarray, stack_gap: np.ndarray, buf_d: np.ndarray, buf_i: np.ndarray,
) -> tuple[int, float, float, float]:
    """One ICP step's correspondences: each source point moved by `t` and its nearest target
    row within sqrt(b2) (normals estimated where first needed). Fills moved[:cnt], match[:cnt];
    returns cnt and the matched moved points' centroid."""
    cnt = 0
    cx = cy = cz = 0.0
    for i in range(src.shape[0]):
        px = t[0, 0] * src[i, 0] + t[0, 1] * src[i, 1] + t[0, 2] * src[i, 2] + t[0, 3]
        py = t[1, 0] * src[i, 0] + t[1, 1] * src[i, 1] + t[1, 2] * src[i, 2] + t[1, 3]
        pz = t[2, 0] * src[i, 0] + t[2, 1] * src[i, 1] + t[2, 2] * src[i, 2] + t[2, 3]
        _, j = nearest_row(data, lo, hi, dim, split, left, px, py, pz, b2, guess[i], stack_node, stack_gap)
        if j >= 0:
            guess[i] = j
            moved[cnt, 0], moved[cnt, 1], moved[cnt, 2] = px, py, pz
            match[cnt] = perm[j]
            if not known[perm[j]]:
                normals[perm[j]] = normal_at(
                    data, lo, hi, dim, split, left, j, nr2, normal_nn, stack_node, stack_gap, buf_d, buf_i
                )
                known[perm[j]] = True
            cnt += 1
            cx += px
            cy += py
            cz += pz
    if cnt == 0:
        return 0, 0.0, 0.0, 0.0
    return cnt, cx / cnt, cy / cnt, cz / cnt


@numba.njit(cache=True, nogil=True)
def _normal_equations(
    tgt: np.ndarray, normals: np.ndarray, moved: np.ndarray, match: np.ndarray, cnt: int,
    cx: float, cy: float, cz: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The damped 6x6 point-to-plane normal equations (lower triangle of h, and g) about the
    centroid (cx, cy, cz): rotation vector, then translation."""
    h = np.zeros((6, 6))
    g = np.zeros(6)
    row = np.empty(6)
    for m in range(cnt):
        j = match[m]
        nx, ny, nz = normals[j, 0], normals[j, 1], normals[j, 2]
        ax, ay, az = moved[m, 0] - cx, moved[m, 1] - cy, moved[m, 2] - cz
        row[0] = ay * nz - az * ny
        row[1] = az * nx - ax * nz
        row[2] = ax * ny - ay * nx
        row[3], row[4], row[5] = nx, ny, nz
        b = (tgt[j, 0] - moved[m, 0]) * nx + (tgt[j, 1] - moved[m, 1]) * ny + (tgt[j, 2] - moved[m, 2]) * nz
        for u in range(6):  # the lower triangle: all the Cholesky solve reads
            g[u] += row[u] * b
            for v in range(u + 1):
                h[u, v] += row[u] * row[v]
    # A little damping keeps steps bounded along directions the geometry does not fix.
    damp = 1e-6 * ((h[0, 0] + h[1, 1] + h[2, 2] + h[3, 3] + h[4, 4] + h[5, 5]) / 6.0 + 1e-12)
    for u in range(6):
        h[u, u] += damp
    return h, g


@numba.njit(cache=True, nogil=True)
def _stepped(x: np.ndarray, prev: np.ndarray, cx: float, cy: float, cz: float) -> np.ndarray:
    """`prev` after the step x (rotation vector about the centroid, then translation)."""
    r = _rotvec(x[0], x[1], x[2])
    step = np.zeros((4, 4))
    step[:3, :3] = r
    step[3, 3] = 1.0
    step[0, 3] = cx - (r[0, 0] * cx + r[0, 1] * cy + r[0, 2] * cz) + x[3]
    step[1, 3] = cy - (r[1, 0] * cx + r[1, 1] * cy + r[1, 2] * cz) + x[4]
    step[2, 3] = cz - (r[2, 0] * cx + r[2, 1] * cy + r[2, 2] * cz) + x[5]
    t = np.zeros((4, 4))
    for i in range(4):
        for j in range(4):
            acc = 0.0
            for k in range(4):
                acc += step[i, k] * prev[k, j]
            t[i, j] = acc
    return t


@numba.njit(cache=True, nogil=True)
def icp_kernel(
    src: np.ndarray, tgt: np.ndarray, normals: np.ndarray, known: np.ndarray,
    normal_radius: float, normal_nn: int,
    data: np.ndarray, perm: np.ndarray, lo: np.ndarray, hi: np.ndarray, dim: np.ndarray,
    split: np.ndarray, left: np.ndarray, stack: int,
    init: np.ndarray, max_dist: float, iters: int, tol_t: float, tol_r: float,
) -> np.ndarray:
    """Point-to-plane ICP, linearised about the matched points' centroid (see registration).

    normals[j] is read only where known[j]; a target point matched without a known normal
    gets it here (as `estimate_normals` with normal_radius, normal_nn would give it), so a
    large target pays only for the points the source reaches.
    """
    buf_d = np.empty(4 * max(normal_nn, 1))
    buf_i = np.empty(4 * max(normal_nn, 1), np.int64)
    nr2 = normal_radius * normal_radius
    t = init.copy()
    n = src.shape[0]
    centre = np.ones(4)
    for c in range(3):
        s = 0.0
        for i in range(n):
            s += src[i, c]
        centre[c] = s / n
    older = t.copy()
    prev = t.copy()
    moved = np.empty((n, 3))
    match = np.empty(n, np.int64)
    guess = np.full(n, -1, np.int64)  # each source point's last match (a row of `data`)
    stack_node = np.empty(stack, np.int64)
    stack_gap = np.empty(stack, np.float64)
    b2 = max_dist * max_dist
    for _ in range(iters):
        cnt, cx, cy, cz = _correspond(
            src, t, normals, known, nr2, normal_nn, data, perm, lo, hi, dim, split, left, b2, guess,
            moved, match, stack_node, stack_gap, buf_d, buf_i,
        )
        if cnt < 6:
            break
        h, g = _normal_equations(tgt, normals, moved, match, cnt, cx, cy, cz)
        x, ok = _solve_spd(h, g)
        if not ok:
            break
        older = prev
        prev = t
        t = _stepped(x, prev, cx, cy, cz)
        rot = math.sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
        sh = math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5])
        if rot < tol_r and sh < tol_t:
            break
        # A two-cycle (correspondences flipping between two sets) never meets the step test:
        # stop when the rotation is back within tolerance of two steps earlier. (Asking the
        # shift to be back too gave the same poses on 48 benchmark views, 10 % slower.)
        if pose_gap(t, older, centre)[0] < tol_r:
            break
    return t
