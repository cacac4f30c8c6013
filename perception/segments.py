"""A scene's objects as clusters of points, and what the sensor saw through.

Clusters are DBSCAN pieces joined across gaps a few centimetres wide (depth dropouts split
shiny tools into pieces), unless the sensor saw through the gap: the line-of-sight test
(`FreeSpace`) asks whether the space between them was seen empty from the viewpoint.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from perception.registration import point_spacing

#: Clusters closer than this (m) are one: depth dropouts split shiny tools into pieces...
CLUSTER_GAP = 0.025
#: ...unless the sensor saw through the gap: most of the midpoints between the pieces' closest
#: points lie in free space (a return this far (m) behind them, none before).
GAP_MARGIN = 0.004
GAP_PAIRS = 64


class FreeSpace:
    """Line-of-sight test against a whole scene seen from `viewpoint`."""

    def __init__(self, pts: np.ndarray, viewpoint: np.ndarray) -> None:
        rel = pts - viewpoint
        self.range = np.linalg.norm(rel, axis=1)
        self.view = viewpoint
        self.tree = cKDTree(rel / np.maximum(self.range, 1e-9)[:, None])
        # Angular spacing of the scene's rays: a few of it is "the same ray".
        self.step = 3.0 * point_spacing(pts) / max(float(np.median(self.range)), 1e-6)
        #: Per scene point, the index of the cluster it belongs to (-1: none, a support).
        self.owner = np.full(len(pts), -1, dtype=np.int64)

    def _rays(self, pts: np.ndarray) -> list[tuple[float, list[int]]]:
        """Per point: its range and the scene points on (nearly) the same ray."""
        if len(pts) == 0:
            return []
        rel = pts - self.view
        r = np.linalg.norm(rel, axis=1)
        hits = self.tree.query_ball_point(rel / np.maximum(r, 1e-9)[:, None], self.step)
        return list(zip(r.tolist(), hits, strict=True))

    def violations(self, pts: np.ndarray, margin: float) -> int:
        """How many of `pts` lie in space the sensor saw through (a return behind, none before)."""
        return sum(self._seen_through(ri, h, margin) for ri, h in self._rays(pts))

    def line_of_sight(self, pts: np.ndarray, margin: float, own: int) -> tuple[int, int]:
        """How many of `pts` lie in space the sensor saw through, and how many behind (by more
        than `margin`) a return of a cluster but `own`: one pass over their rays."""
        seen = hidden = 0
        for ri, h in self._rays(pts):
            if h:
                seen += self._seen_through(ri, h, margin)
                k = h[int(np.argmin(self.range[h]))]
                hidden += bool(self.range[k] < ri - margin and self.owner[k] >= 0 and self.owner[k] != own)
        return seen, hidden

    def _seen_through(self, ri: float, h: list[int], margin: float) -> bool:
        # Seen through: the sensor measured something farther along this ray and nothing
        # nearer. A ray without any return (dropout, sky) is no evidence either way.
        if not h:
            return False
        rng = self.range[h]
        return float(rng.min()) > ri - margin and float(rng.max()) > ri + margin


def clusters(
    pts: np.ndarray, spacing: float, gap: float = 0.0, seen: Callable[[np.ndarray], int] | None = None
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Euclidean clusters, largest first: (point indices, gap-free piece of each point).

    Pieces are DBSCAN clusters with a gap of ~4 point spacings; pieces closer than `gap`
    (m) to each other are then one cluster: shiny, dark tools lose depth in patches and fall
    apart into pieces a centimetre or two apart. `seen(points)`: how many of the points lie
    in space the sensor saw through; pieces whose gap it saw through stay apart.
    """
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    labels = np.asarray(pcd.cluster_dbscan(eps=max(4.0 * spacing, 0.004), min_points=5))
    parts = [np.flatnonzero(labels == k) for k in range(int(labels.max()) + 1)] if len(labels) else []
    groups = _join_close(pts, parts, gap, seen) if gap > 0 and len(parts) > 1 else [[p] for p in parts]
    out = []
    for g in groups:
        idx = np.concatenate(g)
        if len(idx) < 30:
            continue
        piece = np.concatenate([np.full(len(p), k) for k, p in enumerate(g)])
        order = np.argsort(idx, kind="stable")
        out.append((idx[order], piece[order]))
    out.sort(key=lambda c: -len(c[0]))
    return out


def _join_close(
    pts: np.ndarray, parts: list[np.ndarray], gap: float, seen: Callable[[np.ndarray], int] | None = None
) -> list[list[np.ndarray]]:
    """The index arrays grouped: arrays whose points come within `gap` (m) share a group.

    With `seen` (see `clusters`), only when most midpoints of their closest point pairs lie
    where the sensor did not see through.
    """
    parent = list(range(len(parts)))

    def root(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    trees = [cKDTree(pts[p]) for p in parts]
    lo = np.array([pts[p].min(0) for p in parts])
    hi = np.array([pts[p].max(0) for p in parts])
    for i in range(len(parts)):
        for j in range(i + 1, len(parts)):
            # Bounding boxes farther apart than the gap cannot hold close points.
            if (np.maximum(lo[i], lo[j]) - np.minimum(hi[i], hi[j]) > gap).any():
                continue
            if root(i) == root(j):
                continue
            close = trees[i].sparse_distance_matrix(trees[j], gap, output_type="ndarray")
            if not len(close):
                continue
            if seen is not None:
                near = close[np.argsort(close["v"], kind="stable")[:GAP_PAIRS]]
                mids = 0.5 * (pts[parts[i][near["i"]]] + pts[parts[j][near["j"]]])
                if seen(mids) > 0.5 * len(mids):
                    continue
            parent[root(i)] = root(j)
    groups: dict[int, list[np.ndarray]] = {}
    for i, p in enumerate(parts):
        groups.setdefault(root(i), []).append(p)
    return list(groups.values())
