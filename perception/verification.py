"""Tests a recognition hypothesis must pass: whether the scene is a surface at all, how much of
it the placed template explains where it lies (both directions), which of the template's
points the sensor could see, and whether two placed templates would fill the same space.

The confidence of a detection is `Explained.confidence`: the geometric mean of the share
of the template's visible points the scene explains and the share of the scene's points in
the template's space the template explains. Either alone is fooled: any dense cloud explains
a small template's points (a 5 cm noise cube explained a nut's completely), and a small
template explains the few points it lies on in a big one (a screw on a box's face).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from perception.icp import strided
from perception.kdtree import KDTree
from perception.support import plane_axes

if TYPE_CHECKING:
    from perception.segments import FreeSpace

#: Points whose neighbourhood's flatness `surface_variation` looks at.
SURFACE_SAMPLES = 300
#: ...within this many point spacings of each.
SURFACE_SPACINGS = 6.0
#: The scene's points in a template's space: within this many tolerances of a template point.
BACK_REACH = 3.0
#: `local_share` counts the gap-free pieces holding at least this share of the points an instance explains.
LIES_ON = 0.2


def surface_variation(pts: np.ndarray, spacing: float) -> float:
    """Median over sampled points of lambda_min / (lambda_0 + lambda_1 + lambda_2), the
    eigenvalues of their neighbourhood's covariance (Pauly et al. 2002): ~0 on a surface,
    edges and corners included (0.01-0.1), 1/3 in a volume of scattered points."""
    if len(pts) < 10:
        return 1.0 / 3.0
    tree = KDTree(pts)
    count, cov = tree.spread_within(pts[strided(len(pts), SURFACE_SAMPLES)], SURFACE_SPACINGS * spacing)
    ok = count >= 5
    if not ok.any():
        return 1.0 / 3.0
    ev = np.linalg.eigvalsh(cov[ok])
    total = np.maximum(ev.sum(axis=1), 1e-30)
    return float(np.median(ev[:, 0] / total))


def visible(pts: np.ndarray, viewpoint: np.ndarray | None) -> np.ndarray:
    """Mask of the points a sensor at `viewpoint` sees (not hidden behind the others: open3d's
    hidden point removal, Katz et al. 2007); all of them without a viewpoint."""
    if viewpoint is None or len(pts) < 4:
        return np.ones(len(pts), dtype=bool)
    reach = float(np.linalg.norm(pts - viewpoint, axis=1).max())
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(pts)))
    try:
        _, idx = pcd.hidden_point_removal(np.asarray(viewpoint, dtype=np.float64), 100.0 * reach)
    except RuntimeError:  # a degenerate (flat) hull
        return np.ones(len(pts), dtype=bool)
    mask = np.zeros(len(pts), dtype=bool)
    mask[np.asarray(idx, dtype=np.int64)] = True
    return mask


@dataclass(frozen=True)
class Explained:
    """How a placed template and the scene's points explain each other."""

    #: Share of the template's visible points with a scene point within the tolerance.
    visible: float
    #: Share of the scene's points in the template's space (within BACK_REACH tolerances of
    #: a template point) that lie within the tolerance of one.
    back: float
    #: Extent (m) of the scene points explained over the extent of the visible template points.
    size: float

    @property
    def confidence(self) -> float:
        """Geometric mean of `visible` and `back`, in [0, 1]."""
        return math.sqrt(max(self.visible, 0.0) * max(self.back, 0.0))


def two_way(
    placed: np.ndarray, template_hits: np.ndarray, scene: np.ndarray, tol: float,
    viewpoint: np.ndarray | None,
) -> Explained:
    """placed: (N,3) template points in the scene; template_hits: which have a scene point
    within `tol` (m); scene: (M,3) the scene points the template may explain."""
    seen = visible(placed, viewpoint)
    share = float(template_hits[seen].mean()) if seen.any() else 0.0
    d, _ = cKDTree(placed).query(scene, k=1, distance_upper_bound=BACK_REACH * tol)
    near = np.isfinite(d)
    hit = d <= tol
    back = float(hit.sum() / near.sum()) if near.any() else 0.0
    extent = float(np.linalg.norm(np.ptp(placed[seen], axis=0))) if seen.any() else 0.0
    got = float(np.linalg.norm(np.ptp(scene[hit], axis=0))) if hit.sum() >= 2 else 0.0
    return Explained(share, back, got / extent if extent > 0 else 0.0)


def inside_columns(
    a: np.ndarray, b: np.ndarray, support: tuple[np.ndarray, np.ndarray], tol: float, cell: float = 0.005
) -> float:
    """Share of points `a` within the space `b` fills: a column of `cell` on the support
    plane that holds points of `b`, between their lowest and highest (`tol` m beyond)."""
    if not len(a) or not len(b):
        return 0.0
    c, n = support
    frame = np.stack([*plane_axes(n), n])
    qa, qb = (a - c) @ frame.T, (b - c) @ frame.T
    ka = np.floor(qa[:, :2] / cell).astype(np.int64)
    kb = np.floor(qb[:, :2] / cell).astype(np.int64)
    lo = np.minimum(ka.min(0), kb.min(0))
    width = int(max(ka[:, 1].max(), kb[:, 1].max()) - lo[1] + 1)
    key_a = (ka[:, 0] - lo[0]) * width + (ka[:, 1] - lo[1])
    key_b = (kb[:, 0] - lo[0]) * width + (kb[:, 1] - lo[1])
    cells, inv = np.unique(key_b, return_inverse=True)
    zlo = np.full(len(cells), np.inf)
    zhi = np.full(len(cells), -np.inf)
    np.minimum.at(zlo, inv, qb[:, 2])
    np.maximum.at(zhi, inv, qb[:, 2])
    pos = np.clip(np.searchsorted(cells, key_a), 0, len(cells) - 1)
    hit = cells[pos] == key_a
    z = qa[:, 2]
    inside = hit & (z > zlo[pos] - tol) & (z < zhi[pos] + tol)
    return float(inside.mean())


@dataclass(frozen=True)
class Cluster:
    """A cluster's points and, per point, the gap-free piece of it the point belongs to."""

    pts: np.ndarray
    pieces: np.ndarray
    #: Points an earlier instance in the cluster explains.
    claimed: np.ndarray
    #: The cluster's index among the scene's clusters (-1: unknown).
    label: int = -1
    #: The earlier instances' template points, placed in the scene.
    placed: tuple[np.ndarray, ...] = ()
    #: The mean colour of the points each earlier instance explains (None: no colour).
    colours: tuple[np.ndarray | None, ...] = ()


def local_share(
    cluster: Cluster, moved: np.ndarray, tol: float, radius: float, claimed: bool = True
) -> float:
    """Share of the cluster's points near an instance (`moved`) that it explains.

    Near: within `radius` of its centre, in a piece of which it explains at least a tenth or
    which holds LIES_ON of what it explains, or (with `claimed`) explained by an earlier
    instance (what that instance left over is not an object).
    """
    d, _ = cKDTree(moved).query(cluster.pts, k=1, distance_upper_bound=tol)
    hit = np.isfinite(d)
    n_piece = np.bincount(cluster.pieces)
    n_hit = np.bincount(cluster.pieces[hit], minlength=len(n_piece))
    # The pieces it lies on count however large they are: a small template explains a tenth
    # of no big surface, and a wrench's strip on a box's face would otherwise see nothing
    # around it.
    touched = (n_hit >= 0.1 * n_piece) | (n_hit >= LIES_ON * max(int(hit.sum()), 1))
    counted = (touched[cluster.pieces] | cluster.claimed) if claimed else (touched[cluster.pieces] & ~cluster.claimed)
    near = counted & (np.linalg.norm(cluster.pts - moved.mean(axis=0), axis=1) < radius)
    return float(hit[near].mean()) if near.sum() >= 10 else 1.0


@dataclass(frozen=True)
class Context:
    """What a scene tells about every hypothesis in it: line of sight, the support surface."""

    free: FreeSpace | None
    #: (point, unit normal towards the objects) of the surface they stand on, if one was found.
    support: tuple[np.ndarray, np.ndarray] | None
