"""Nearest descriptors both ways between two sets of local descriptors (FPFH: 33-D).

A k-d tree does poorly in 33 dimensions (scipy's took 10 ms for 600 x 1,800 descriptors, most
of a registration's matching). Here one BLAS product gives every pair's dot product; one
compiled pass keeps each row's and each column's few best candidates by the expanded distance
|a|^2 + |b|^2 - 2ab, and their exact squared distances (summed in a fixed order) decide: the
expansion only shortlists, so cancellation cannot change the answer. Ties go to the lower index.
"""

from __future__ import annotations

import numba
import numpy as np

#: Candidates kept beyond the k asked for, re-ranked by exact distance.
SHORTLIST_EXTRA = 2


@numba.njit(cache=True, nogil=True)
def _insert(vals: np.ndarray, idx: np.ndarray, size: int, v: float, j: int) -> int:
    """Insert (v, j) into the ascending shortlist vals[:size] (capacity len(vals))."""
    cap = len(vals)
    if size == cap and v >= vals[cap - 1]:
        return size
    pos = size if size < cap else cap - 1
    while pos > 0 and vals[pos - 1] > v:  # strict: an equal value keeps its lower index first
        vals[pos], idx[pos] = vals[pos - 1], idx[pos - 1]
        pos -= 1
    vals[pos], idx[pos] = v, j
    return size + 1 if size < cap else size


@numba.njit(cache=True, nogil=True)
def _exact_best(x: np.ndarray, ys: np.ndarray, cand: np.ndarray, n_cand: int, k: int) -> np.ndarray:
    """The k of cand[:n_cand] (rows of ys) nearest to x by exact squared distance."""
    d = np.empty(n_cand)
    for c in range(n_cand):
        s = 0.0
        row = ys[cand[c]]
        for u in range(x.shape[0]):
            e = x[u] - row[u]
            s += e * e
        d[c] = s
    out = np.empty(k, np.int64)
    used = np.zeros(n_cand, np.bool_)
    for r in range(k):
        best = -1
        for c in range(n_cand):
            if not used[c] and (best < 0 or d[c] < d[best] or (d[c] == d[best] and cand[c] < cand[best])):
                best = c
        used[best] = True
        out[r] = cand[best]
    return out


@numba.njit(cache=True, nogil=True)
def _select(a: np.ndarray, b: np.ndarray, dots: np.ndarray, k_a: int, k_b: int, extra: int) -> tuple[np.ndarray, np.ndarray]:
    na, nb = a.shape[0], b.shape[0]
    a2 = np.empty(na)
    for i in range(na):
        a2[i] = np.dot(a[i], a[i])
    b2 = np.empty(nb)
    for j in range(nb):
        b2[j] = np.dot(b[j], b[j])
    cap_a, cap_b = min(k_a + extra, nb), min(k_b + extra, na)
    col_v = np.full((nb, cap_b), np.inf)
    col_i = np.zeros((nb, cap_b), np.int64)
    col_n = np.zeros(nb, np.int64)
    row_v = np.empty(cap_a)
    row_i = np.empty(cap_a, np.int64)
    a2b = np.empty((na, k_a), np.int64)
    for i in range(na):
        n_row = 0
        for j in range(nb):
            p = dots[i, j]
            n_row = _insert(row_v, row_i, n_row, b2[j] - 2.0 * p, j)
            col_n[j] = _insert(col_v[j], col_i[j], col_n[j], a2[i] - 2.0 * p, i)
        a2b[i] = _exact_best(a[i], b, row_i, n_row, k_a)
    b2a = np.empty((nb, k_b), np.int64)
    for j in range(nb):
        b2a[j] = _exact_best(b[j], a, col_i[j], col_n[j], k_b)
    return a2b, b2a


def nearest_descriptors(a: np.ndarray, b: np.ndarray, k_a: int = 1, k_b: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """((Na, k_a), (Nb, k_b)) indices: each row of `a`'s k_a nearest rows of `b` and each row
    of `b`'s k_b nearest rows of `a`, nearest first (Euclidean). k is capped at the other set's
    size; both sets must be non-empty and of one dimension."""
    a = np.ascontiguousarray(a, dtype=np.float64)
    b = np.ascontiguousarray(b, dtype=np.float64)
    if a.ndim != 2 or b.ndim != 2 or a.shape[1] != b.shape[1] or not len(a) or not len(b):
        raise ValueError(f"need two non-empty (N, D) arrays of one D; got {a.shape} and {b.shape}")
    if k_a < 1 or k_b < 1:
        raise ValueError("k must be at least 1")
    k_a, k_b = min(k_a, len(b)), min(k_b, len(a))
    return _select(a, b, a @ b.T, k_a, k_b, SHORTLIST_EXTRA)
