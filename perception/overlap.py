"""How well two clouds explain each other under a pose, at the data's own resolution, and which
points are isolated (no surface around them: sensor outliers, flying pixels).

Overlap-aware: a pose is judged by the share of *each* cloud the other explains, so a partial
view may be any part of a model and a model any part of a scene. Where both clouds have
colour, an explained pair counts fully only when the colours agree: a slide along a textured
face explains the geometry as well as the true pose, not the print on it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from perception.icp import strided
from perception.kdtree import KDTree

#: A point is isolated when fewer than this many other points lie...
OUTLIER_NEIGHBOURS = 3
#: ...within this many median point spacings of it (a surface point has ~50 there; a point
#: of uniform clutter in a view's bounding box has about one).
OUTLIER_RADIUS = 4.0
#: Two colours agree when no rgb channel differs by more than this ([0, 1]).
COLOUR_TOL = 0.15
#: Weight of colour agreement in `Overlap.score` (the rest is geometry).
COLOUR_WEIGHT = 0.5
#: Points each direction of `overlap` looks at (evenly strided): the share is a mean.
SCORE_POINTS = 2000


def isolated(pts: np.ndarray, sample: int = 2000) -> np.ndarray:
    """Mask of the (N,3) points with fewer than OUTLIER_NEIGHBOURS others within
    OUTLIER_RADIUS median point spacings (of `sample` evenly strided points)."""
    k = OUTLIER_NEIGHBOURS + 1  # the point itself is counted
    if len(pts) <= k:
        return np.zeros(len(pts), dtype=bool)
    tree = KDTree(pts)
    spacing = float(np.median(tree.nearest_other(strided(len(pts), sample))))
    return tree.count_within(pts, OUTLIER_RADIUS * spacing, k) < k


@dataclass(frozen=True)
class Overlap:
    """What a pose explains: shares of each cloud, and of colour agreement among them."""

    #: Share of the (moved) source points with a target point within the distance.
    source: float
    #: Share of the target points with a moved source point within the distance.
    target: float
    #: Share of the explained pairs whose colours agree (None: a cloud has no colour).
    colour: float | None = None

    @property
    def score(self) -> float:
        """Geometric mean of both shares, weighted by colour agreement when known, in [0, 1]."""
        geo = math.sqrt(max(self.source, 0.0) * max(self.target, 0.0))
        if self.colour is None:
            return geo
        return geo * (1.0 - COLOUR_WEIGHT + COLOUR_WEIGHT * self.colour)


def overlap(
    src: np.ndarray,
    tgt: np.ndarray,
    src_tree: KDTree,
    tgt_tree: KDTree,
    transform: np.ndarray,
    dist: float,
    src_rgb: np.ndarray | None = None,
    tgt_rgb: np.ndarray | None = None,
) -> Overlap:
    """The overlap of source (N,3) moved by `transform` with target (M,3), k-d trees of both
    given, within `dist` (m); colours (N,3), (M,3) in [0, 1] or None."""
    si = strided(len(src), SCORE_POINTS)
    ti = strided(len(tgt), SCORE_POINTS)
    r, t = transform[:3, :3], transform[:3, 3]
    d_s, j_s = tgt_tree.query(src[si] @ r.T + t, distance_upper_bound=dist)
    hit_s = np.isfinite(d_s)
    # Target points taken back into the source frame: the same distances, no tree to build.
    d_t, j_t = src_tree.query((tgt[ti] - t) @ r, distance_upper_bound=dist)
    hit_t = np.isfinite(d_t)
    colour = None
    if src_rgb is not None and tgt_rgb is not None and (hit_s.any() or hit_t.any()):
        gap_s = np.abs(src_rgb[si[hit_s]] - tgt_rgb[j_s[hit_s]]).max(axis=1)
        gap_t = np.abs(tgt_rgb[ti[hit_t]] - src_rgb[j_t[hit_t]]).max(axis=1)
        colour = float(np.mean(np.concatenate([gap_s, gap_t]) <= COLOUR_TOL))
    return Overlap(float(hit_s.mean()), float(hit_t.mean()), colour)


def chamfer(
    src: np.ndarray, tgt: np.ndarray, src_tree: KDTree, tgt_tree: KDTree, transform: np.ndarray, tau: float
) -> float:
    """Mean truncated squared distance source->target plus target->source (m^2) under
    `transform` (k-d trees of both clouds given)."""
    r, t = transform[:3, :3], transform[:3, 3]
    # Bounded queries (inf beyond tau, truncated to tau below) give the same sums, and prune
    # most of the search.
    d1, _ = tgt_tree.query(src @ r.T + t, distance_upper_bound=tau)
    d2, _ = src_tree.query((tgt - t) @ r, distance_upper_bound=tau)
    return float(np.mean(np.minimum(d1, tau) ** 2) + np.mean(np.minimum(d2, tau) ** 2))


#: A point tells two poses apart when its truncated residuals under them differ by more than
#: this share of the truncation distance (the bulk both poses fit differs by the noise only).
DECISIVE_SHARE = 0.5


def decisive(
    src: np.ndarray, tgt: np.ndarray, src_tree: KDTree, tgt_tree: KDTree,
    transforms: list[np.ndarray], tau: float,
) -> list[float]:
    """Per pose, the truncated squared residuals (m^2, both directions) summed over the points
    the poses disagree on: lower is better.

    Poses that explain nearly the same shares (a box turned end for end, a board whose flip
    only a small hole breaks, a bottle turned about its axis) differ only where the shape is
    asymmetric; over all points (a chamfer) the bulk's residuals, which every pose fits to the
    noise, outweigh those few, and the pose ICP fitted more tightly wins. Only the points whose
    residuals differ between the poses by more than DECISIVE_SHARE of `tau` count here.
    """
    res_s, res_t = [], []
    for t in transforms:
        r, p = t[:3, :3], t[:3, 3]
        d1, _ = tgt_tree.query(src @ r.T + p, distance_upper_bound=tau)
        d2, _ = src_tree.query((tgt - p) @ r, distance_upper_bound=tau)
        res_s.append(np.minimum(d1, tau))
        res_t.append(np.minimum(d2, tau))
    costs = np.zeros(len(transforms))
    for res in (np.array(res_s), np.array(res_t)):
        split = res.max(axis=0) - res.min(axis=0) > DECISIVE_SHARE * tau
        costs += (res[:, split] ** 2).sum(axis=1)
    return [float(c) for c in costs]
