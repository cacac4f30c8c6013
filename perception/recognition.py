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
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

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
from perception.segments import CLUSTER_GAP, GAP_MARGIN, FreeSpace, clusters
from perception.support import above_support
from perception.verification import inside_columns, surface_variation, two_way

#: A detection needs this share of its template's points explained...
MIN_SCORE = 0.5
#: ...and (when its cluster is isolated) this share of the cluster's points explained.
MIN_COVERAGE = 0.6
#: Share of the scene points within half the object's size of an instance it must explain.
MIN_LOCAL_COVERAGE = 0.5
#: ...within this many object sizes of its centre (beyond the template, so a part embedded
#: in a larger surface sees that surface around it).
LOCAL_RADIUS = 0.75
#: ...counting the gap-free pieces holding at least this share of the points it explains.
LIES_ON = 0.2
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
#: Largest difference (rgb, [0,1]) of the mean colours of matched template and scene points.
MAX_COLOUR_GAP = 0.12


#: Largest share of template points placed under the support surface.
MAX_SUNK = 0.1


#: A cluster whose median surface variation (`verification.surface_variation`) exceeds this
#: is scattered points, not a surface: real Kinect, stereo and rig clusters 0.008-0.06,
#: uniform noise 0.25-0.28 (a volume: 1/3).
MAX_SURFACE_VARIATION = 0.15

#: Acceptance: a detection's confidence (`Detection.score`) at least this...
MIN_CONFIDENCE = 0.0
#: ...and the scene points it explains spanning this share of its visible points' extent.
MIN_SIZE = 0.0

#: Changes whenever the recogniser's decisions on the same input may change; caches of its
#: outcomes (the learning tables' object evidence) are keyed by it.
VERSION = "7"

@dataclass(frozen=True)
class Detection:
    """One object instance found in a scene."""

    name: str
    #: (4, 4) pose mapping the template's points into the scene frame.
    transform: np.ndarray
    #: Confidence in [0, 1] (`verification.Explained.confidence`): the geometric mean of the
    #: share of the template's visible points the scene explains and the share of the scene's
    #: points in the template's space the template explains.
    score: float
    #: Which of the object's templates matched (index into its list).
    template: int = 0
    #: RMS (m) of the explained template points' distances.
    inlier_rmse: float = 0.0
    #: Share of the scene cluster's points explained by this instance.
    coverage: float = 0.0
    #: Centroid (m, scene frame) of the template points placed in the scene.
    centre: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: Share of all the template's points explained by the scene (seen or not), in [0, 1].
    fit: float = 0.0
    #: Share of the scene's points in the template's space the template explains, in [0, 1].
    back: float = 0.0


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
        """templates: object id -> one cloud or a list of clouds (views), any cloud form."""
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
        free = None if vp is None else FreeSpace(pts, vp)
        above, support = above_support(pts, self.seed, viewpoint=vp)
        above_idx = np.flatnonzero(above)
        pts, rgb = pts[above], (rgb[above] if rgb is not None else None)
        if len(pts) < 10:
            return []
        spacing = point_spacing(pts)
        out: list[Detection] = []
        # Pieces join across a gap the sensor did not see through (missing depth on a shiny
        # tool), not across one where it saw the turntable between them (a block beside a saw).
        seen = None if free is None else (lambda mids: free.violations(mids, max(2.0 * spacing, GAP_MARGIN)))
        found = clusters(pts, spacing, CLUSTER_GAP, seen)
        if free is not None:
            for k, (cluster, _) in enumerate(found):
                free.owner[above_idx[cluster]] = k
        ctx = _Context(free, support)
        for k, (cluster, pieces) in enumerate(found):
            # Scattered points (sensor noise, a cloud of clutter) are no object's surface: a
            # 5 cm cube of noise explained a nut's template completely.
            if surface_variation(pts[cluster], spacing) > MAX_SURFACE_VARIATION:
                continue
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
        # Both ways where the template lies: its visible points explained by the scene, and
        # the scene's points in its space explained by it (`verification`).
        ex = two_way(moved, inl, pts, tol, None if ctx.free is None else ctx.free.view)
        if ex.confidence < MIN_CONFIDENCE or ex.size < MIN_SIZE:
            return None
        c = moved.mean(axis=0)
        det = Detection(
            tpl.name, t, ex.confidence, tpl.index, float(rmse), coverage, (float(c[0]), float(c[1]), float(c[2])),
            float(fit), ex.back,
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


def _apart(a: np.ndarray, b: np.ndarray, support: tuple[np.ndarray, np.ndarray]) -> bool:
    """Two placed templates share no space: at most MAX_OVERLAP of either inside the other's."""
    return (
        inside_columns(a, b, support, OVERLAP_MARGIN) <= MAX_OVERLAP
        and inside_columns(b, a, support, OVERLAP_MARGIN) <= MAX_OVERLAP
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
class _Context:
    """What a scene tells about every hypothesis in it: line of sight, the support surface."""

    free: FreeSpace | None
    #: (point, unit normal towards the objects) of the surface they stand on, if one was found.
    support: tuple[np.ndarray, np.ndarray] | None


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


