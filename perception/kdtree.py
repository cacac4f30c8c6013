"""A compiled 3-D k-d tree and the registration kernels that run on it: point-to-plane ICP,
normal estimation, the sample consensus's edge filter and inlier counts, voxel cells.

ICP dominated registration (60 % of a call): each step was ~25 small numpy operations around
one scipy query, so Python overhead cost as much as the search. Here the whole loop, search
included, runs compiled (numba, no fast-math, sequential sums in a fixed order): bit-for-bit
repeatable on one machine, and free of the GIL, so independent calls may run in threads.
"""

from __future__ import annotations

import math

import numba
import numpy as np

LEAF_SIZE = 8


@numba.njit(cache=True)
def _build(pts: np.ndarray, leaf_size: int) -> tuple[np.ndarray, ...]:
    # Sliding-midpoint splits (as scipy's cKDTree): the middle of the widest side, one
    # partition pass per node, no sorting.
    n = pts.shape[0]
    perm = np.arange(n)
    cap = 2 * n + 1
    lo = np.zeros(cap, np.int64)
    hi = np.zeros(cap, np.int64)
    dim = np.full(cap, -1, np.int64)  # -1: a leaf
    split = np.zeros(cap, np.float64)
    left = np.zeros(cap, np.int64)
    level = np.zeros(cap, np.int64)
    hi[0] = n
    count = 1
    todo = np.zeros(cap, np.int64)  # nodes still to split (a stack)
    top = 1
    while top > 0:
        top -= 1
        k = todo[top]
        a, b = lo[k], hi[k]
        if b - a <= leaf_size:
            continue
        best, d, mid = -1.0, 0, 0.0
        for c in range(3):
            mn, mx = np.inf, -np.inf
            for i in range(a, b):
                v = pts[perm[i], c]
                mn = min(mn, v)
                mx = max(mx, v)
            if mx - mn > best:
                best, d, mid = mx - mn, c, 0.5 * (mn + mx)
        # Points below `mid` to the left, the rest to the right.
        i, j = a, b - 1
        while i <= j:
            if pts[perm[i], d] < mid:
                i += 1
            else:
                perm[i], perm[j] = perm[j], perm[i]
                j -= 1
        if i == a or i == b:  # all points equal along every side (or float ties): one leaf
            continue
        dim[k] = d
        split[k] = mid
        left[k] = count
        lo[count], hi[count] = a, i
        lo[count + 1], hi[count + 1] = i, b
        level[count] = level[count + 1] = level[k] + 1
        todo[top], todo[top + 1] = count, count + 1
        top += 2
        count += 2
    # The search stack holds at most one node per level: its size is the depth + 1.
    return perm, lo[:count], hi[:count], dim[:count], split[:count], left[:count], level[:count].max() + 2


@numba.njit(cache=True, nogil=True)
def nearest_row(
    data: np.ndarray, lo: np.ndarray, hi: np.ndarray, dim: np.ndarray, split: np.ndarray,
    left: np.ndarray, x: float, y: float, z: float, bound2: float, start: int,
    stack_node: np.ndarray, stack_gap: np.ndarray, skip: int = -1,
) -> tuple[float, int]:
    """(squared distance, row in `data`) of the nearest point closer than sqrt(bound2), other
    than row `skip`; -1 if none.

    `start` (a row, or -1) is a guess, e.g. the previous ICP step's match: its distance bounds
    the search from the outset, which prunes most of it; the answer is the same.
    """
    best, best_i = bound2, -1
    if start >= 0:
        dx, dy, dz = data[start, 0] - x, data[start, 1] - y, data[start, 2] - z
        d2 = dx * dx + dy * dy + dz * dz
        if d2 < best:
            best, best_i = d2, start
    stack_node[0], stack_gap[0] = 0, 0.0
    sp = 1
    while sp > 0:
        sp -= 1
        k = stack_node[sp]
        if stack_gap[sp] >= best:
            continue
        while dim[k] >= 0:
            c = dim[k]
            diff = (x if c == 0 else (y if c == 1 else z)) - split[k]
            if diff < 0.0:
                near, far = left[k], left[k] + 1
            else:
                near, far = left[k] + 1, left[k]
            g = diff * diff
            if g < best:
                stack_node[sp], stack_gap[sp] = far, g
                sp += 1
            k = near
        for i in range(lo[k], hi[k]):
            dx, dy, dz = data[i, 0] - x, data[i, 1] - y, data[i, 2] - z
            d2 = dx * dx + dy * dy + dz * dz
            if d2 < best and i != skip:
                best, best_i = d2, i
    return best, best_i


@numba.njit(cache=True, nogil=True)
def _query(
    data: np.ndarray, perm: np.ndarray, lo: np.ndarray, hi: np.ndarray, dim: np.ndarray,
    split: np.ndarray, left: np.ndarray, stack: int, q: np.ndarray, bound: float,
) -> tuple[np.ndarray, np.ndarray]:
    n = q.shape[0]
    dist = np.full(n, np.inf)
    idx = np.full(n, perm.shape[0], np.int64)
    b2 = bound * bound if bound < np.inf else np.inf
    stack_node = np.empty(stack, np.int64)
    stack_gap = np.empty(stack, np.float64)
    for r in range(n):
        d2, i = nearest_row(
            data, lo, hi, dim, split, left, q[r, 0], q[r, 1], q[r, 2], b2, -1, stack_node, stack_gap
        )
        if i >= 0:
            dist[r] = math.sqrt(d2)
            idx[r] = perm[i]
    return dist, idx


class KDTree:
    """Nearest neighbours among fixed 3-D points; `query` answers like scipy's cKDTree with k=1."""

    def __init__(self, points: np.ndarray) -> None:
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
        self.n = len(pts)
        if self.n == 0:
            raise ValueError("KDTree needs at least one point")
        perm, lo, hi, dim, split, left, stack = _build(pts, LEAF_SIZE)
        # Leaves read consecutive rows: the points are stored in tree order.
        self.arrays = (np.ascontiguousarray(pts[perm]), perm, lo, hi, dim, split, left, int(stack))

    def query(
        self, x: np.ndarray, k: int = 1, distance_upper_bound: float = np.inf
    ) -> tuple[np.ndarray, np.ndarray]:
        """(distances, indices) of each row's nearest point; (inf, n) beyond the bound."""
        if k != 1:
            raise ValueError("KDTree.query answers k=1 only")
        q = np.ascontiguousarray(x, dtype=np.float64).reshape(-1, 3)
        return _query(*self.arrays, q, float(distance_upper_bound))

    def count_within(self, x: np.ndarray, radius: float, cap: int) -> np.ndarray:
        """Per row of x, how many tree points lie within `radius` (m), counted up to `cap`."""
        q = np.ascontiguousarray(x, dtype=np.float64).reshape(-1, 3)
        return _count_within(*self.arrays, q, float(radius) ** 2, int(cap))

    def spread_within(self, x: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
        """Per row of x: how many tree points lie within `radius` (m), and the (3,3)
        covariance of those points (zeros when fewer than 2)."""
        q = np.ascontiguousarray(x, dtype=np.float64).reshape(-1, 3)
        return _spread_within(*self.arrays, q, float(radius) ** 2)

    def nearest_other(self, rows: np.ndarray) -> np.ndarray:
        """Distance from each given point of the tree to its nearest *other* point (what
        cKDTree's second neighbour of a point queried against its own tree is); inf if none."""
        return _query_other(*self.arrays, np.ascontiguousarray(rows, dtype=np.int64))


@numba.njit(cache=True, nogil=True)
def _count_within(
    data: np.ndarray, perm: np.ndarray, lo: np.ndarray, hi: np.ndarray, dim: np.ndarray,
    split: np.ndarray, left: np.ndarray, stack: int, q: np.ndarray, r2: float, cap: int,
) -> np.ndarray:
    out = np.zeros(q.shape[0], np.int64)
    stack_node = np.empty(stack, np.int64)
    for r in range(q.shape[0]):
        x, y, z = q[r, 0], q[r, 1], q[r, 2]
        count = 0
        stack_node[0] = 0
        sp = 1
        while sp > 0 and count < cap:
            sp -= 1
            k = stack_node[sp]
            while dim[k] >= 0:
                c = dim[k]
                diff = (x if c == 0 else (y if c == 1 else z)) - split[k]
                near, far = (left[k], left[k] + 1) if diff < 0.0 else (left[k] + 1, left[k])
                if diff * diff <= r2:
                    stack_node[sp] = far
                    sp += 1
                k = near
            for i in range(lo[k], hi[k]):
                dx, dy, dz = data[i, 0] - x, data[i, 1] - y, data[i, 2] - z
                if dx * dx + dy * dy + dz * dz <= r2:
                    count += 1
        out[r] = min(count, cap)
    return out


@numba.njit(cache=True, nogil=True)
def _spread_within(
    data: np.ndarray, perm: np.ndarray, lo: np.ndarray, hi: np.ndarray, dim: np.ndarray,
    split: np.ndarray, left: np.ndarray, stack: int, q: np.ndarray, r2: float,
) -> tuple[np.ndarray, np.ndarray]:
    counts = np.zeros(q.shape[0], np.int64)
    cov = np.zeros((q.shape[0], 3, 3))
    stack_node = np.empty(stack, np.int64)
    for r in range(q.shape[0]):
        x, y, z = q[r, 0], q[r, 1], q[r, 2]
        n = 0
        m = np.zeros(3)
        mm = np.zeros((3, 3))
        stack_node[0] = 0
        sp = 1
        while sp > 0:
            sp -= 1
            k = stack_node[sp]
            while dim[k] >= 0:
                c = dim[k]
                diff = (x if c == 0 else (y if c == 1 else z)) - split[k]
                near, far = (left[k], left[k] + 1) if diff < 0.0 else (left[k] + 1, left[k])
                if diff * diff <= r2:
                    stack_node[sp] = far
                    sp += 1
                k = near
            for i in range(lo[k], hi[k]):
                d0, d1, d2 = data[i, 0] - x, data[i, 1] - y, data[i, 2] - z
                if d0 * d0 + d1 * d1 + d2 * d2 <= r2:
                    n += 1
                    # Moments about the query point (near the points: no cancellation).
                    v = (d0, d1, d2)
                    for a in range(3):
                        m[a] += v[a]
                        for b in range(3):
                            mm[a, b] += v[a] * v[b]
        counts[r] = n
        if n >= 2:
            for a in range(3):
                for b in range(3):
                    cov[r, a, b] = mm[a, b] / n - (m[a] / n) * (m[b] / n)
    return counts, cov


@numba.njit(cache=True, nogil=True)
def _query_other(
    data: np.ndarray, perm: np.ndarray, lo: np.ndarray, hi: np.ndarray, dim: np.ndarray,
    split: np.ndarray, left: np.ndarray, stack: int, rows: np.ndarray,
) -> np.ndarray:
    # inverse permutation: where each original point sits in `data`
    where = np.empty(perm.shape[0], np.int64)
    for i in range(perm.shape[0]):
        where[perm[i]] = i
    stack_node = np.empty(stack, np.int64)
    stack_gap = np.empty(stack, np.float64)
    out = np.full(rows.shape[0], np.inf)
    for r in range(rows.shape[0]):
        own = where[rows[r]]
        d2, _ = nearest_row(
            data, lo, hi, dim, split, left, data[own, 0], data[own, 1], data[own, 2], np.inf, -1,
            stack_node, stack_gap, own,
        )
        out[r] = math.sqrt(d2)
    return out


@numba.njit(cache=True, nogil=True)
def bounds(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(min, max) corners of (N,3) points, N >= 1."""
    lo = pts[0].copy()
    hi = pts[0].copy()
    for i in range(1, pts.shape[0]):
        for c in range(3):
            lo[c] = min(lo[c], pts[i, c])
            hi[c] = max(hi[c], pts[i, c])
    return lo, hi


@numba.njit(cache=True, nogil=True)
def _smallest_eigvec(a00: float, a01: float, a02: float, a11: float, a12: float, a22: float) -> tuple[float, float, float]:
    """Unit eigenvector of the smallest eigenvalue of a symmetric 3x3 matrix (closed form:
    trigonometric eigenvalues, then the largest cross product of two rows of A - l*I, as
    open3d's normal estimation does); (0, 0, 1) when the matrix is zero or isotropic."""
    scale = max(abs(a00), abs(a01), abs(a02), abs(a11), abs(a12), abs(a22))
    if scale <= 0.0:
        return 0.0, 0.0, 1.0
    a00, a01, a02, a11, a12, a22 = a00 / scale, a01 / scale, a02 / scale, a11 / scale, a12 / scale, a22 / scale
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    p = math.sqrt((b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * (a01 * a01 + a02 * a02 + a12 * a12)) / 6.0)
    if p < 1e-12:
        return 0.0, 0.0, 1.0
    det = (b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02))
    half = min(1.0, max(-1.0, det / (2.0 * p * p * p)))
    low = q + 2.0 * p * math.cos(math.acos(half) / 3.0 + 2.0 * math.pi / 3.0)
    r0 = (a00 - low, a01, a02)
    r1 = (a01, a11 - low, a12)
    r2 = (a02, a12, a22 - low)
    best, bx, by, bz = -1.0, 0.0, 0.0, 1.0
    for u, v in ((r0, r1), (r0, r2), (r1, r2)):
        cx = u[1] * v[2] - u[2] * v[1]
        cy = u[2] * v[0] - u[0] * v[2]
        cz = u[0] * v[1] - u[1] * v[0]
        n2 = cx * cx + cy * cy + cz * cz
        if n2 > best:
            best, bx, by, bz = n2, cx, cy, cz
    if best <= 0.0:
        return 0.0, 0.0, 1.0
    s = 1.0 / math.sqrt(best)
    return bx * s, by * s, bz * s


@numba.njit(cache=True, nogil=True)
def _keep_nearest(d: np.ndarray, idx: np.ndarray, size: int, k: int) -> int:
    """Move the k smallest of d[:size] (with their idx) to the front, in no particular order
    (a covariance does not need one): in-place quickselect, middle pivots; returns k."""
    lo_, hi_ = 0, size - 1
    while lo_ < hi_:
        pivot = d[(lo_ + hi_) // 2]
        i, j = lo_, hi_
        while i <= j:
            while d[i] < pivot:
                i += 1
            while d[j] > pivot:
                j -= 1
            if i <= j:
                d[i], d[j] = d[j], d[i]
                idx[i], idx[j] = idx[j], idx[i]
                i += 1
                j -= 1
        if k - 1 <= j:
            hi_ = j
        elif k - 1 >= i:
            lo_ = i
        else:
            break
    return k


@numba.njit(cache=True, nogil=True)
def normal_at(
    data: np.ndarray, lo: np.ndarray, hi: np.ndarray, dim: np.ndarray, split: np.ndarray,
    left: np.ndarray, r: int, r2: float, max_nn: int, stack_node: np.ndarray,
    stack_gap: np.ndarray, buf_d: np.ndarray, buf_i: np.ndarray,
) -> tuple[float, float, float]:
    """Unoriented normal of data row r from its max_nn nearest within sqrt(r2) (buffers: the
    search stacks and two of 4 * max_nn entries)."""
    cap = buf_d.shape[0]
    x, y, z = data[r, 0], data[r, 1], data[r, 2]
    # Points within the radius are gathered unsorted; only when more than `cap` are found are
    # they cut to the max_nn nearest (which then bounds the search).
    size = 0
    bound = r2
    stack_node[0], stack_gap[0] = 0, 0.0
    sp = 1
    while sp > 0:
        sp -= 1
        k = stack_node[sp]
        if stack_gap[sp] > bound:
            continue
        while dim[k] >= 0:
            c = dim[k]
            diff = (x if c == 0 else (y if c == 1 else z)) - split[k]
            near, far = (left[k], left[k] + 1) if diff < 0.0 else (left[k] + 1, left[k])
            if diff * diff <= bound:
                stack_node[sp], stack_gap[sp] = far, diff * diff
                sp += 1
            k = near
        for i in range(lo[k], hi[k]):
            dx, dy, dz = data[i, 0] - x, data[i, 1] - y, data[i, 2] - z
            d2 = dx * dx + dy * dy + dz * dz
            if d2 <= bound:
                if size == cap:
                    size = _keep_nearest(buf_d, buf_i, size, max_nn)
                    bound = buf_d[:max_nn].max()
                    if d2 > bound:
                        continue
                buf_d[size], buf_i[size] = d2, i
                size += 1
    if size > max_nn:
        size = _keep_nearest(buf_d, buf_i, size, max_nn)
    if size < 3:
        return 0.0, 0.0, 1.0
    mx = my = mz = 0.0
    for s in range(size):
        i = buf_i[s]
        mx += data[i, 0]
        my += data[i, 1]
        mz += data[i, 2]
    mx, my, mz = mx / size, my / size, mz / size
    c00 = c01 = c02 = c11 = c12 = c22 = 0.0
    for s in range(size):
        i = buf_i[s]
        dx, dy, dz = data[i, 0] - mx, data[i, 1] - my, data[i, 2] - mz
        c00 += dx * dx
        c01 += dx * dy
        c02 += dx * dz
        c11 += dy * dy
        c12 += dy * dz
        c22 += dz * dz
    return _smallest_eigvec(c00, c01, c02, c11, c12, c22)


@numba.njit(cache=True, nogil=True)
def _normals(
    data: np.ndarray, perm: np.ndarray, lo: np.ndarray, hi: np.ndarray, dim: np.ndarray,
    split: np.ndarray, left: np.ndarray, stack: int, radius: float, max_nn: int,
) -> np.ndarray:
    out = np.empty((data.shape[0], 3))
    stack_node = np.empty(stack, np.int64)
    stack_gap = np.empty(stack, np.float64)
    buf_d = np.empty(4 * max_nn)
    buf_i = np.empty(4 * max_nn, np.int64)
    for r in range(data.shape[0]):
        out[perm[r]] = normal_at(
            data, lo, hi, dim, split, left, r, radius * radius, max_nn, stack_node, stack_gap, buf_d, buf_i
        )
    return out


def _check_normal_params(radius: float, max_nn: int) -> None:
    if not (radius > 0 and math.isfinite(radius)) or max_nn < 3:
        raise ValueError(f"need a positive radius and max_nn >= 3; got {radius}, {max_nn}")


class LazyNormals:
    """Normals of a tree's points estimated by ICP when it first matches a point (as
    `estimate_normals` gives them, unoriented: point-to-plane ICP does not see the sign, its
    normal equations are the same to the bit). Shared by the ICP runs on one target."""

    def __init__(self, n: int, radius: float, max_nn: int) -> None:
        _check_normal_params(radius, max_nn)
        self.radius, self.max_nn = float(radius), int(max_nn)
        self.normals = np.zeros((n, 3))
        self.known = np.zeros(n, np.bool_)


def estimate_normals(tree: KDTree, radius: float, max_nn: int) -> np.ndarray:
    """(N,3) unit normals of the tree's points (input order), unoriented: the smallest principal
    axis of each point's `max_nn` nearest neighbours within `radius` (itself included), as
    open3d's hybrid-search normal estimation; (0, 0, 1) with fewer than 3 neighbours.
    Single-threaded and deterministic; ~3x cheaper in CPU than open3d's."""
    _check_normal_params(radius, max_nn)
    return _normals(*tree.arrays, float(radius), int(max_nn))


@numba.njit(cache=True, nogil=True)
def voxel_cells(pts: np.ndarray, voxel: float) -> tuple[np.ndarray, np.ndarray]:
    """((N,3) int64 cells floor(pts / voxel) shifted to start at 0, (3,) their extents + 1)."""
    n = pts.shape[0]
    keys = np.empty((n, 3), np.int64)
    lo = np.full(3, np.iinfo(np.int64).max)
    hi = np.full(3, np.iinfo(np.int64).min)
    for i in range(n):
        for c in range(3):
            k = np.int64(math.floor(pts[i, c] / voxel))
            keys[i, c] = k
            lo[c] = min(lo[c], k)
            hi[c] = max(hi[c], k)
    for i in range(n):
        for c in range(3):
            keys[i, c] -= lo[c]
    return keys, hi - lo + 1
