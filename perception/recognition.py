"""Object recognition in a scene cloud from several templates per object (paper 3.2).

Pipeline: points above the supporting plane (turntable/table) -> Euclidean clusters (pieces
joined across small gaps) -> keypoints by uniform (voxel) downsampling at a density set by
each object's size -> normals -> colour-aware FPFH -> correspondences -> sample-consensus
grouping of geometrically consistent correspondences, plus principal-axis starts -> screened
ICP -> verification (share of template points explained, inlier RMSE, colour agreement, share
of the cluster and of its surroundings explained, not sunk in the support, free space, not
mostly hidden behind another object, a close fit) -> several instances per object by removing
what a detection explains -> no two detections filling the same space.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import open3d as o3d
from scipy import ndimage
from scipy.spatial import ConvexHull, Delaunay, QhullError, cKDTree

from domains.errors import RecognitionError
from perception.consensus import match_features, sample_consensus
from perception.icp import evaluate, icp_point_to_plane, subsample
from perception.kdtree import KDTree
from perception.registration import (
    Prepared,
    clean_pcd,
    occupied_voxels,
    point_spacing,
    prepare,
    to_pcd,
)

#: A detection needs this share of its template's points explained...
MIN_SCORE = 0.5
#: ...and (when its cluster is isolated) this share of the cluster's points explained.
MIN_COVERAGE = 0.6
#: Share of the scene points within half the object's size of an instance it must explain.
MIN_LOCAL_COVERAGE = 0.5
#: ...within this many object sizes of its centre (beyond the template, so a part embedded
#: in a larger surface sees that surface around it).
LOCAL_RADIUS = 0.75
#: Largest share of template points that lie, unexplained, in space the sensor saw through.
MAX_FREE_SPACE = 0.15
#: Largest share of a detection's template points inside the space a better one fills.
MAX_OVERLAP = 0.1
#: ...counting points up to this (m) beyond the other's lowest and highest in a column.
OVERLAP_MARGIN = 0.004
#: Largest share of template points hidden (unexplained) behind another cluster.
MAX_HIDDEN = 0.25
#: A template point fits closely within this many scene point spacings (~2 sigma of the
#: Kinect's noise at 0.7 m): which of the hypotheses in a cluster wins.
TIGHT_FIT = 3.0
#: ...and at least this share of the template points it explains fit closely after a short
#: polish at that distance (correct detections 0.91-1.0, a board over two red blocks 0.85).
MIN_TIGHT = 0.88
#: Clusters closer than this (m) are one: depth dropouts split shiny tools into pieces...
CLUSTER_GAP = 0.025
#: ...unless the sensor saw through the gap: most of the midpoints between the pieces' closest
#: points lie in free space (a return this far (m) behind them, none before).
GAP_MARGIN = 0.004
GAP_PAIRS = 64
#: Hypotheses whose coarse-ICP score is this far below the acceptance score (or below the
#: best hypothesis) skip the fine ICP stage: it moves scores by a few points, not by this.
FINE_GATE = 0.15
#: ...and a second hypothesis gets it only when its coarse score is this close to the best.
FINE_TIE = 0.05
#: Screening of ICP starts: iterations, how many go on, and how far below the acceptance
#: score (share of keypoints within a voxel) a start may be and still go on.
SCREEN_ITERS = 6
SCREEN_KEEP = 2
SCREEN_GATE = 0.3
#: Largest share of template points placed under the support surface.
MAX_SUNK = 0.1
#: A further support surface (the turntable's top on the desk) is parallel to the first
#: within 3 degrees; a plane through several objects' tops tilts more (6.8 deg, measured).
SUPPORT_PARALLEL = math.cos(math.radians(3.0))
#: Points beyond a support's footprint stay with an object on it when they are joined to
#: it in steps of at most this (m).
OVERHANG_STEP = 0.006
#: Largest difference (rgb, [0,1]) of the mean colours of matched template and scene points.
MAX_COLOUR_GAP = 0.12


#: Changes whenever the recogniser's decisions on the same input may change; caches of its
#: outcomes (the learning tables' object evidence) are keyed by it.
VERSION = "7"

@dataclass(frozen=True)
class Detection:
    """One object instance found in a scene."""

    name: str
    #: (4, 4) pose mapping the template's points into the scene frame.
    transform: np.ndarray
    #: Share of the template's points explained by the scene, in [0, 1].
    score: float
    #: Which of the object's templates matched (index into its list).
    template: int = 0
    #: RMS (m) of the explained template points' distances.
    inlier_rmse: float = 0.0
    #: Share of the scene cluster's points explained by this instance.
    coverage: float = 0.0
    #: Centroid (m, scene frame) of the template points placed in the scene.
    centre: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class _Template:
    name: str
    index: int
    prep: Prepared
    extent: float  # bounding-box diagonal (m)
    colour: np.ndarray | None  # mean rgb
    tree: KDTree = field(repr=False)


class Recognizer:
    """Finds instances of known objects in scene clouds."""

    def __init__(
        self,
        templates: Mapping[str, Any],
        *,
        descriptor: str = "fpfh-colour",
        seed: int = 0,
        min_score: float = MIN_SCORE,
        min_coverage: float = MIN_COVERAGE,
        max_iter: int = 20_000,
    ) -> None:
        """templates: object id -> one cloud or a list of clouds (views), CONTRACTS.md §6."""
        if not isinstance(templates, Mapping) or not templates:
            raise RecognitionError("Recognizer needs a non-empty dict: object id -> template cloud(s)")
        self.seed = seed
        self.min_score = min_score
        self.min_coverage = min_coverage
        self.max_iter = max_iter
        self.descriptor = descriptor
        self._templates: list[_Template] = []
        for name, clouds in templates.items():
            views = clouds if isinstance(clouds, list | tuple) else [clouds]
            if not views:
                raise RecognitionError(f"object {name!r} has no template")
            pcds = [clean_pcd(cloud, f"template {name!r}[{i}]") for i, cloud in enumerate(views)]
            # One keypoint spacing per object, on a coarse grid: the scene cluster is then
            # prepared once per spacing, not once per template view.
            voxel = _object_voxel([np.asarray(p.points) for p in pcds])
            for i, pcd in enumerate(pcds):
                pts = np.asarray(pcd.points)
                extent = float(np.linalg.norm(pts.max(0) - pts.min(0)))
                prep = prepare(pcd, voxel, descriptor)
                col = np.asarray(pcd.colors).mean(0) if pcd.has_colors() else None
                self._templates.append(
                    _Template(name, i, prep, extent, col, prep.fine_tree)
                )
        self._by_key = {(t.name, t.index): t for t in self._templates}

    @property
    def names(self) -> list[str]:
        """The object ids this recogniser knows."""
        return sorted({t.name for t in self._templates})

    def find(self, scene: object, *, viewpoint: object = (0.0, 0.0, 0.0)) -> list[Detection]:
        """Every known object instance in `scene`, best first; [] when none is there.

        viewpoint: sensor position (m) in the scene's frame (the origin for camera-frame
        clouds, as PCL's sensor origin); None skips the free-space check.
        """
        pcd = clean_pcd(scene, "scene")
        pts = np.asarray(pcd.points)
        rgb = np.asarray(pcd.colors) if pcd.has_colors() else None
        vp = None if viewpoint is None else np.asarray(viewpoint, dtype=np.float64)
        free = None if vp is None else _FreeSpace(pts, vp)
        above, support = _above_support(pts, self.seed, viewpoint=vp)
        above_idx = np.flatnonzero(above)
        pts, rgb = pts[above], (rgb[above] if rgb is not None else None)
        if len(pts) < 10:
            return []
        spacing = point_spacing(pts)
        out: list[Detection] = []
        # Pieces join across a gap the sensor did not see through (missing depth on a shiny
        # tool), not across one where it saw the turntable between them (a block beside a saw).
        seen = None if free is None else (lambda mids: free.violations(mids, max(2.0 * spacing, GAP_MARGIN)))
        clusters = _clusters(pts, spacing, CLUSTER_GAP, seen)
        if free is not None:
            for k, (cluster, _) in enumerate(clusters):
                free.owner[above_idx[cluster]] = k
        ctx = _Context(free, support)
        for k, (cluster, pieces) in enumerate(clusters):
            out.extend(self._in_cluster(pts[cluster], None if rgb is None else rgb[cluster], pieces, ctx, k))
        out.sort(key=lambda d: -d.score * (0.5 + 0.5 * d.coverage))
        return out if support is None else self._solid(out, support)

    def _solid(self, dets: list[Detection], support: tuple[np.ndarray, np.ndarray]) -> list[Detection]:
        """The detections, best first, without those that would stand inside a better one.

        Two things cannot fill the same space: a second wrench fitted on what the first left
        over, a second board spanning a red block and the first board's end.
        """
        kept: list[tuple[Detection, np.ndarray]] = []
        for d in dets:
            pts = self._placed(d)
            if all(_apart(pts, other, support) for _, other in kept):
                kept.append((d, pts))
        return [d for d, _ in kept]

    def _beside(
        self, moved: np.ndarray, rgb: np.ndarray | None, explained: np.ndarray, coverage: float,
        cluster: _Cluster, ctx: _Context,
    ) -> bool:
        """Whether an instance (`moved`, explaining `explained` of the cluster's remaining points)
        stands beside the cluster's earlier instances rather than on their leftovers.

        Beside (a bolt touching the screw found first): it explains most of what they left, as
        of a cluster of its own, looks different (a green nut fits a green planer's corner
        that the planer's template view does not cover) and shares no space with them. Not so
        a screw on the part of a saw its view does not cover (0.49 of what the saw left).
        """
        if ctx.support is None or rgb is None or not explained.any() or coverage < self.min_coverage:
            return False
        mine = rgb[explained].mean(axis=0)
        return all(
            c is not None and float(np.abs(mine - c).max()) > MAX_COLOUR_GAP for c in cluster.colours
        ) and all(_apart(moved, e, ctx.support) for e in cluster.placed)

    def _placed(self, d: Detection) -> np.ndarray:
        """The detection's template points (its half-voxel copy) placed in the scene."""
        t = self._by_key[(d.name, d.template)]
        return np.asarray(t.prep.fine.points) @ d.transform[:3, :3].T + d.transform[:3, 3]

    # ------------------------------------------------------------------ per cluster

    def _in_cluster(
        self, pts: np.ndarray, rgb: np.ndarray | None, pieces: np.ndarray, ctx: _Context, label: int = -1
    ) -> list[Detection]:
        """pieces: per point, which gap-free piece of the cluster it belongs to; label: the cluster's index."""
        found: list[Detection] = []
        placed: list[np.ndarray] = []
        colours: list[np.ndarray | None] = []
        remaining = np.ones(len(pts), dtype=bool)
        for _ in range(4):  # at most a few instances share one cluster
            idx = np.flatnonzero(remaining)
            if len(idx) < 30:
                break
            cluster = _Cluster(pts, pieces, ~remaining, label, tuple(placed), tuple(colours))
            best = self._best(pts[idx], None if rgb is None else rgb[idx], cluster, ctx)
            if best is None:
                break
            det, explained = best
            found.append(det)
            placed.append(self._placed(det))
            colours.append(None if rgb is None else rgb[idx[explained]].mean(axis=0))
            remaining[idx[explained]] = False
        return found

    def _best(
        self, pts: np.ndarray, rgb: np.ndarray | None, cluster: _Cluster, ctx: _Context
    ) -> tuple[Detection, np.ndarray] | None:
        ext = float(np.linalg.norm(pts.max(0) - pts.min(0)))
        mean_col = rgb.mean(0) if rgb is not None else None
        scene_pcd = to_pcd(pts, rgb)
        scene_tree = cKDTree(pts)
        spacing = point_spacing(pts)
        cache: dict[float, Prepared] = {}
        best: tuple[float, Detection, np.ndarray] | None = None
        for tpl in self._templates:
            # A cluster much larger than the object holds other things too; far smaller is
            # at most a sliver of it: either way this template is tried only when plausible.
            if ext < 0.25 * tpl.extent:
                continue
            if mean_col is not None and tpl.colour is not None:
                if float(np.abs(mean_col - tpl.colour).max()) > 0.45:
                    continue
            voxel = tpl.prep.voxel
            if voxel not in cache:
                try:
                    cache[voxel] = prepare(scene_pcd, voxel, self.descriptor)
                except Exception:  # too few points at this resolution
                    continue
            sprep = cache[voxel]
            res = self._match(tpl, sprep, scene_tree, pts, rgb, cluster, ctx, spacing)
            if res is None:
                continue
            det, explained, tight = res
            # Within one cluster the interpretation that explains most of it wins: a small
            # tool fitting well on part of a bigger one (a screwdriver along a drill's body)
            # explains only that part. Its template's share that fits closely, not the share
            # within its own (size-scaled) tolerance: a hammer laid loosely over a saw's
            # handle and a red block explains more of them than the saw, at 4 mm RMS, not 1.4.
            quality = tight * det.coverage
            if best is None or quality > best[0]:
                best = (quality, det, explained)
        return None if best is None else (best[1], best[2])

    def _match(
        self,
        tpl: _Template,
        sprep: Prepared,
        scene_tree: cKDTree,
        pts: np.ndarray,
        rgb: np.ndarray | None,
        cluster: _Cluster,
        ctx: _Context,
        spacing: float,
    ) -> tuple[Detection, np.ndarray, float] | None:
        """`pts`: the cluster's points no earlier instance explains; `cluster`: all of them.

        Returns the detection, the mask of `pts` it explains, and the share of its template
        points within TIGHT_FIT point spacings of the scene.
        """
        voxel = tpl.prep.voxel
        # Inlier distance: the keypoint spacing, but never below twice the scene's point
        # spacing (sensor noise): small parts would otherwise score low for noise alone.
        tol = max(voxel, 2.0 * spacing)
        rng = np.random.default_rng(self.seed)
        corr = match_features(tpl.prep.feats, sprep.feats)
        hyps = sample_consensus(
            np.asarray(tpl.prep.down.points),
            np.asarray(sprep.down.points),
            corr,
            1.5 * voxel,
            rng,
            max_iter=self.max_iter,
            keep=3,
        )
        tpl_pts = np.asarray(tpl.prep.fine.points)
        # Coarse ICP on every hypothesis; the fine stage (most of the time) only for those
        # that already come near the acceptance score.
        # Starts: consensus hypotheses plus principal-axis alignments (a flat or sparse view,
        # a shiny wrench of 200 points, has too few distinctive descriptors for consensus).
        starts = [h[0] for h in hyps] + _principal_alignments(tpl_pts, pts)
        # Cheap screening first, since ICP is most of the time: a few coarse iterations on the
        # keypoints for every start; the full coarse stage for the best; the fine stage (on
        # the half-voxel copies) only for those already near the acceptance score.
        s_down, t_down = np.asarray(tpl.prep.down.points), np.asarray(sprep.down.points)
        t_nrm = np.asarray(sprep.down.normals)
        screened = []
        for t0 in starts:
            t = icp_point_to_plane(s_down, t_down, t_nrm, sprep.down_tree, t0, 2.0 * voxel, SCREEN_ITERS)
            screened.append((evaluate(tpl.prep.down, sprep.down_tree, t, voxel)[0], t))
        screened.sort(key=lambda c: -c[0])
        coarse = []
        for q0, t in screened[:SCREEN_KEEP]:
            if q0 < self.min_score - SCREEN_GATE:
                break
            t = icp_point_to_plane(s_down, t_down, t_nrm, sprep.down_tree, t, 2.0 * voxel, 15)
            t = icp_point_to_plane(s_down, t_down, t_nrm, sprep.down_tree, t, voxel, 15)
            coarse.append((evaluate(tpl.prep.fine, scene_tree, t, tol)[0], t))
        coarse.sort(key=lambda c: -c[0])
        best: tuple[float, np.ndarray, float] | None = None
        f_src = subsample(tpl_pts, 3000)  # 3000 points fix a rigid pose as well as 6000
        f_tgt = sprep.fine
        for k, (q, t) in enumerate(coarse):
            if q < self.min_score - FINE_GATE or (k > 0 and q < coarse[0][0] - FINE_TIE):
                continue
            t = icp_point_to_plane(
                f_src, np.asarray(f_tgt.points), sprep.fine_normals, sprep.fine_tree, t, voxel, 30
            )
            fit, rmse = evaluate(tpl.prep.fine, scene_tree, t, tol)
            if best is None or fit > best[0]:
                best = (fit, t, rmse)
        if best is None and coarse:
            best = (coarse[0][0], coarse[0][1], float("inf"))
        if best is None or best[0] < self.min_score:
            return None
        fit, t, rmse = best
        moved = tpl_pts @ t[:3, :3].T + t[:3, 3]
        d_t, nn = scene_tree.query(moved, k=1, distance_upper_bound=tol)
        inl = np.isfinite(d_t)
        if rgb is not None and tpl.prep.fine.has_colors():
            # Means of the matched points, not per-point gaps: texture and the fine copy's
            # averaged colours make single points differ while the surfaces agree.
            gap = np.abs(np.asarray(tpl.prep.fine.colors)[inl].mean(0) - rgb[nn[inl]].mean(0)).max()
            if float(gap) > MAX_COLOUR_GAP:
                return None
        d_s, _ = cKDTree(moved).query(pts, k=1, distance_upper_bound=1.5 * tol)
        explained = np.isfinite(d_s)
        coverage = float(explained.sum()) / max(1, len(pts))
        # An isolated cluster this instance does not mostly explain is another object
        # (e.g. a red block the size of a board's corner); skip the check in merged clusters.
        isolated = len(pts) == len(cluster.pts) and len(pts) < 1.5 * len(tpl_pts)
        if isolated and coverage < self.min_coverage:
            return None
        if rmse > 0.75 * tol or not math.isfinite(rmse):
            return None
        # Around the instance, the scene must mostly be the instance: a small part's template
        # also fits on a patch of a bigger object (a screw on a red block's face). Of the
        # cluster's points only those in the gap-free pieces the instance lies on count (not a
        # block 2 cm away), and those an earlier instance explains (a fragment left over by
        # that instance, a patch of a planer's side, is not a nut of its own) unless this one
        # stands beside that one (`_beside`).
        claimed = bool(cluster.placed) and not self._beside(moved, rgb, explained, coverage, cluster, ctx)
        local_share = _local_share(cluster, moved, 1.5 * tol, LOCAL_RADIUS * tpl.extent, claimed)
        if local_share < MIN_LOCAL_COVERAGE:
            return None
        # Template points the sensor should have seen (nothing in front of them) but did not:
        # a red block is half a board, the other half would lie where the camera sees through.
        # Template points under the support surface: the object would stand in the table
        # (half a hammer on a red block, the other half sunk in the turntable).
        if ctx.support is not None:
            sunk = float(((moved - ctx.support[0]) @ ctx.support[1] < -2.0 * tol).mean())
            if sunk > MAX_SUNK:
                return None
        if ctx.free is not None:
            seen_through, hidden = ctx.free.line_of_sight(moved[~inl], tol, cluster.label)
            if seen_through / len(moved) > MAX_FREE_SPACE:
                return None
            # Much of it hidden behind another object: a red block beside a drill is a board
            # whose other half stands behind the drill, as far as this view can tell; so
            # little of a known object's view missing behind another is taken as it.
            if hidden / len(moved) > MAX_HIDDEN:
                return None
        c = moved.mean(axis=0)
        det = Detection(
            tpl.name, t, float(fit), tpl.index, float(rmse), coverage, (float(c[0]), float(c[1]), float(c[2]))
        )
        # Closeness after a short polish at that distance: the pose above is fitted within a
        # voxel (7-10 mm for the big objects) and may sit a millimetre or two off.
        near = TIGHT_FIT * spacing
        t_close = icp_point_to_plane(f_src, np.asarray(f_tgt.points), sprep.fine_normals, sprep.fine_tree, t, near, 10)
        d_c, _ = scene_tree.query(tpl_pts @ t_close[:3, :3].T + t_close[:3, 3], k=1, distance_upper_bound=near)
        tight = float(np.isfinite(d_c).mean())
        # Most of what it explains must fit closely: a board laid over two red blocks of
        # different heights, a hammer over a saw's handle and a block fit only loosely.
        if tight < MIN_TIGHT * fit:
            return None
        return det, explained, tight


def _inside_columns(
    a: np.ndarray, b: np.ndarray, support: tuple[np.ndarray, np.ndarray], tol: float, cell: float = 0.005
) -> float:
    """Share of points `a` within the space `b` fills: a column of `cell` on the support
    plane that holds points of `b`, between their lowest and highest (`tol` m beyond)."""
    if not len(a) or not len(b):
        return 0.0
    c, n = support
    frame = np.stack([*_plane_axes(n), n])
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


def _apart(a: np.ndarray, b: np.ndarray, support: tuple[np.ndarray, np.ndarray]) -> bool:
    """Two placed templates share no space: at most MAX_OVERLAP of either inside the other's."""
    return (
        _inside_columns(a, b, support, OVERLAP_MARGIN) <= MAX_OVERLAP
        and _inside_columns(b, a, support, OVERLAP_MARGIN) <= MAX_OVERLAP
    )


def _principal_alignments(src: np.ndarray, tgt: np.ndarray) -> list[np.ndarray]:
    """The 4 proper rotations (4x4) putting src's principal axes and centroid onto tgt's."""
    cs, ct = src.mean(0), tgt.mean(0)
    _, _, vs = np.linalg.svd(src - cs, full_matrices=False)
    _, _, vt = np.linalg.svd(tgt - ct, full_matrices=False)
    out = []
    for signs in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        d = np.array([signs[0], signs[1], 1.0])
        r = vt.T @ np.diag(d) @ vs
        if np.linalg.det(r) < 0:
            d[2] = -1.0
            r = vt.T @ np.diag(d) @ vs
        t = np.eye(4)
        t[:3, :3] = r
        t[:3, 3] = ct - r @ cs
        out.append(t)
    return out


@dataclass(frozen=True)
class _Cluster:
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


def _local_share(
    cluster: _Cluster, moved: np.ndarray, tol: float, radius: float, claimed: bool = True
) -> float:
    """Share of the cluster's points near an instance (`moved`) that it explains.

    Near: within `radius` of its centre, in a piece of which it explains at least a tenth
    or (with `claimed`) explained by an earlier instance (what that instance left over is not
    an object).
    """
    d, _ = cKDTree(moved).query(cluster.pts, k=1, distance_upper_bound=tol)
    hit = np.isfinite(d)
    n_piece = np.bincount(cluster.pieces)
    touched = np.bincount(cluster.pieces[hit], minlength=len(n_piece)) >= 0.1 * n_piece
    counted = (touched[cluster.pieces] | cluster.claimed) if claimed else (touched[cluster.pieces] & ~cluster.claimed)
    near = counted & (np.linalg.norm(cluster.pts - moved.mean(axis=0), axis=1) < radius)
    return float(hit[near].mean()) if near.sum() >= 10 else 1.0


@dataclass(frozen=True)
class _Context:
    """What a scene tells about every hypothesis in it: line of sight, the support surface."""

    free: _FreeSpace | None
    #: (point, unit normal towards the objects) of the surface they stand on, if one was found.
    support: tuple[np.ndarray, np.ndarray] | None


class _FreeSpace:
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


def object_voxel(pts: np.ndarray) -> float:
    """Keypoint spacing (m) for an object: 1/25 of its diagonal, no finer than 1.5x the spacing."""
    diag = float(np.linalg.norm(pts.max(0) - pts.min(0)))
    return max(diag / 25.0, 1.5 * point_spacing(pts), 1e-4)


#: Fewest keypoints a template view should have: consensus needs distinctive points.
MIN_KEYPOINTS = 120
_VOXEL_STEP = 1.2


def _snap(voxel: float) -> float:
    """`voxel` rounded to a power of 1.2 (m): objects of similar size share one."""
    return float(_VOXEL_STEP ** round(math.log(voxel) / math.log(_VOXEL_STEP)))


def _object_voxel(views: list[np.ndarray]) -> float:
    """One keypoint spacing (m) for all of an object's template views (see `object_voxel`).

    Finer (down to 1.5x the point spacing) while a view would keep fewer than MIN_KEYPOINTS:
    a thin or sparsely seen object (a wrench) has too few at 1/25 of its diagonal.
    """
    floor = max(1.5 * point_spacing(v) for v in views)
    voxel = max(_snap(max(object_voxel(v) for v in views)), floor)
    while voxel / _VOXEL_STEP >= floor and min(occupied_voxels(v, voxel) for v in views) < MIN_KEYPOINTS:
        voxel /= _VOXEL_STEP
    return voxel


def _above_support(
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
        # plane through the tops of a hammer and two blocks has their sides beneath it.
        if viewpoint is not None and far.sum() > 3 * near.sum() + 0.05 * inl.sum():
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


def _plane_axes(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors spanning the plane with unit normal `n` (with n, a right-handed frame)."""
    a = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    return a, np.cross(n, a)


def _largest_patch(plane_pts: np.ndarray, c: np.ndarray, n: np.ndarray, cell: float = 0.01) -> np.ndarray:
    """The plane points of its largest connected patch (occupied `cell` grid, gaps of a cell closed)."""
    a, b = _plane_axes(n)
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
    a, b = _plane_axes(n)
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
    a, b = _plane_axes(n)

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


def _clusters(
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

    With `seen` (see `_clusters`), only when most midpoints of their closest point pairs lie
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
