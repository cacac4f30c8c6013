"""Sample consensus on descriptor correspondences (SAC-IA/RANSAC), vectorised and seeded.

Correspondences are nearest descriptors in both directions; 3-point samples drawn from a
`numpy.random.Generator` pass an edge-length prefilter (0.9, as PCL/open3d), get a Kabsch
pose each, and are scored by the correspondences they bring within a distance. No global
random state is touched: the same generator gives the same hypotheses bit for bit.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from domains.se3 import rotation_angle
from perception.descriptor_match import nearest_descriptors


def match_features(src_f: np.ndarray, tgt_f: np.ndarray, k_small: int = 3) -> np.ndarray:
    """(M, 2) index pairs: nearest descriptors source->target and target->source, de-duplicated.

    The smaller cloud's points get their `k_small` nearest descriptors in the larger one: a
    small visible patch of a part has few points, each must have a chance to match.
    """
    k_s = k_small if len(src_f) * 2 < len(tgt_f) else 1
    k_t = k_small if len(tgt_f) * 2 < len(src_f) else 1
    s2t, t2s = nearest_descriptors(src_f, tgt_f, k_s, k_t)
    # Pairs as one integer key each: a 1-D unique, ~5x cheaper than unique rows (same order).
    m = len(tgt_f)
    keys = np.unique(np.concatenate([
        (np.arange(len(src_f))[:, None] * m + s2t).ravel(), (t2s * m + np.arange(m)[:, None]).ravel(),
    ]))
    return np.stack([keys // m, keys % m], axis=1)


def kabsch_batch(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Best rigid transforms (B, 4, 4) mapping point sets p (B, K, 3) onto q (B, K, 3)."""
    pc, qc = p.mean(axis=1, keepdims=True), q.mean(axis=1, keepdims=True)
    h = np.einsum("bki,bkj->bij", p - pc, q - qc)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.einsum("bji,bkj->bik", vt, u)))
    d[d == 0] = 1.0
    dm = np.tile(np.eye(3), (len(p), 1, 1))
    dm[:, 2, 2] = d
    r = np.einsum("bji,bjk,blk->bil", vt, dm, u)
    t = qc[:, 0] - np.einsum("bij,bj->bi", r, pc[:, 0])
    out = np.tile(np.eye(4), (len(p), 1, 1))
    out[:, :3, :3] = r
    out[:, :3, 3] = t
    return out


def sample_consensus(
    src: np.ndarray,
    tgt: np.ndarray,
    corr: np.ndarray,
    dist: float,
    rng: np.random.Generator,
    *,
    max_iter: int = 100_000,
    confidence: float = 0.999,
    batch: int = 4000,
    keep: int = 8,
) -> list[tuple[np.ndarray, int]]:
    """RANSAC over correspondences: up to `keep` distinct (transform, inlier count), best first.

    src, tgt: (N,3), (M,3) points (m); corr: (K,2) index pairs; dist: inlier distance (m).
    """
    if len(corr) < 3:
        return []
    ps, pt = np.ascontiguousarray(src[corr[:, 0]]), np.ascontiguousarray(tgt[corr[:, 1]])
    pp = np.hstack([ps, pt])  # both ends of a correspondence in one row: one gather per edge
    hyps: list[tuple[np.ndarray, int]] = []
    best, done, needed = 0, 0, max_iter
    d2 = dist * dist
    while done < min(needed, max_iter):
        idx = rng.integers(0, len(corr), size=(batch, 3))
        done += batch
        sel = edge_filter(pp, idx, d2)
        if len(sel) == 0:
            continue
        s = idx[sel]
        ts = kabsch_batch(ps[s], pt[s])
        counts = count_inliers(ts, ps, pt, dist)
        order = np.argsort(-counts, kind="stable")[:keep]
        hyps.extend((ts[i], int(counts[i])) for i in order)
        best = max(best, int(counts[order[0]]))
        w = best / len(corr)
        if w > 0:
            denom = math.log(max(1e-12, 1.0 - w**3))
            needed = int(math.ceil(math.log(1.0 - confidence) / denom)) if denom < 0 else max_iter
    hyps.sort(key=lambda h: -h[1])
    return _distinct(hyps, dist, keep)


def _distinct(
    hyps: list[tuple[np.ndarray, int]], dist: float, keep: int
) -> list[tuple[np.ndarray, int]]:
    out: list[tuple[np.ndarray, int]] = []
    for t, c in hyps:
        if all(not same_pose(t, u, dist) for u, _ in out):
            out.append((t, c))
        if len(out) >= keep:
            break
    return out


def same_pose(a: np.ndarray, b: np.ndarray, dist: float, angle: float = 0.2) -> bool:
    """Whether poses a and b turn by less than `angle` (rad) and shift by less than 2 `dist` (m)."""
    return rotation_angle(a[:3, :3].T @ b[:3, :3]) < angle and float(np.linalg.norm(a[:3, 3] - b[:3, 3])) < 2 * dist


# ----------------------------------------------------------------------------- refinement


@numba.njit(cache=True, nogil=True)
def count_inliers(ts: np.ndarray, ps: np.ndarray, pt: np.ndarray, dist: float) -> np.ndarray:
    """Correspondences (ps[k] -> pt[k]) each (B,4,4) hypothesis maps within `dist`."""
    d2 = dist * dist
    out = np.zeros(ts.shape[0], np.int64)
    for b in range(ts.shape[0]):
        r00, r01, r02, t0 = ts[b, 0, 0], ts[b, 0, 1], ts[b, 0, 2], ts[b, 0, 3]
        r10, r11, r12, t1 = ts[b, 1, 0], ts[b, 1, 1], ts[b, 1, 2], ts[b, 1, 3]
        r20, r21, r22, t2 = ts[b, 2, 0], ts[b, 2, 1], ts[b, 2, 2], ts[b, 2, 3]
        c = 0
        for k in range(ps.shape[0]):
            x, y, z = ps[k, 0], ps[k, 1], ps[k, 2]
            dx = r00 * x + r01 * y + r02 * z + t0 - pt[k, 0]
            dy = r10 * x + r11 * y + r12 * z + t1 - pt[k, 1]
            dz = r20 * x + r21 * y + r22 * z + t2 - pt[k, 2]
            if dx * dx + dy * dy + dz * dz < d2:
                c += 1
        out[b] = c
    return out


@numba.njit(cache=True, nogil=True)
def edge_filter(pp: np.ndarray, idx: np.ndarray, d2: float) -> np.ndarray:
    """Rows of the (B,3) samples `idx` into the (K,6) correspondences `pp` (source xyz, target
    xyz) whose three edges have similar lengths at both ends (squared ratio >= 0.81, PCL's /
    open3d's edge-length checker at 0.9) and are longer than sqrt(d2) at the source."""
    keep = np.empty(idx.shape[0], np.int64)
    n = 0
    for s in range(idx.shape[0]):
        ok = True
        for e in range(3):
            u, v = idx[s, e], idx[s, (e + 1) % 3]
            ea = eb = 0.0
            for c in range(3):
                da = pp[u, c] - pp[v, c]
                db = pp[u, 3 + c] - pp[v, 3 + c]
                ea += da * da
                eb += db * db
            if not (min(ea, eb) >= 0.81 * max(ea, eb) and ea > d2):
                ok = False
                break
        if ok:
            keep[n] = s
            n += 1
    return keep[:n]
