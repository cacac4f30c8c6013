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
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from domains.errors import RecognitionError
from perception.consensus import match_features, sample_consensus
from perception.icp import evaluate, icp_point_to_plane, subsample
from perception.registration import (
    Prepared,
    clean_pcd,
    point_spacing,
    prepare,
    to_pcd,
)
from perception.segments import CLUSTER_GAP, GAP_MARGIN, FreeSpace, clusters
from perception.support import above_support
from perception.templates import (
    CoverageBound,
    Frame,
    Template,
    prepare_templates,
    principal_alignments,
    principal_frame,
)
from perception.verification import (
    Cluster,
    Context,
    Explained,
    inside_columns,
    local_share,
    surface_variation,
    two_way,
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
        self._templates = prepare_templates(templates, descriptor)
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
        ctx = Context(free, support)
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
        cluster: Cluster, ctx: Context,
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
        self, pts: np.ndarray, rgb: np.ndarray | None, pieces: np.ndarray, ctx: Context, label: int = -1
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
            cluster = Cluster(pts, pieces, ~remaining, label, tuple(placed), tuple(colours))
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
        self, pts: np.ndarray, rgb: np.ndarray | None, cluster: Cluster, ctx: Context
    ) -> tuple[Detection, np.ndarray] | None:
        ext = float(np.linalg.norm(pts.max(0) - pts.min(0)))
        mean_col = rgb.mean(0) if rgb is not None else None
        scene = _Scene(pts, rgb, to_pcd(pts, rgb), cKDTree(pts), point_spacing(pts), principal_frame(pts))
        cache: dict[float, Prepared] = {}
        bound = CoverageBound(pts)
        plausible: list[tuple[float, int, Template]] = []
        for k, tpl in enumerate(self._templates):
            # A cluster much larger than the object holds other things too; far smaller is
            # at most a sliver of it: either way this template is tried only when plausible.
            if ext < 0.25 * tpl.extent:
                continue
            if mean_col is not None and tpl.colour is not None:
                if float(np.abs(mean_col - tpl.colour).max()) > 0.45:
                    continue
            reach = (tpl.radius + 1.5 * _tolerance(tpl, scene.spacing)) * (1.0 + 1e-6)
            plausible.append((bound.share(reach), k, tpl))
        # The templates that could explain most of the cluster first: a template that cannot
        # explain more of it (`CoverageBound`) than the best so far explains is not tried.
        # Same decision as trying all in order: the best quality, the first template on a tie.
        plausible.sort(key=lambda c: -c[0])
        best: tuple[float, int, Detection, np.ndarray] | None = None
        for most, k, tpl in plausible:
            if best is not None and (most < best[0] or (most == best[0] and k > best[1])):
                continue
            voxel = tpl.prep.voxel
            if voxel not in cache:
                try:
                    cache[voxel] = prepare(scene.pcd, voxel, self.descriptor)
                except Exception:  # too few points at this resolution
                    continue
            res = self._match(tpl, cache[voxel], scene, cluster, ctx)
            if res is None:
                continue
            det, explained, tight = res
            # Within one cluster the interpretation that explains most of it wins: a small
            # tool fitting well on part of a bigger one (a screwdriver along a drill's body)
            # explains only that part. Its template's share that fits closely, not the share
            # within its own (size-scaled) tolerance: a hammer laid loosely over a saw's
            # handle and a red block explains more of them than the saw, at 4 mm RMS, not 1.4.
            quality = tight * det.coverage
            if best is None or quality > best[0] or (quality == best[0] and k < best[1]):
                best = (quality, k, det, explained)
        return None if best is None else (best[2], best[3])

    def _match(
        self, tpl: Template, sprep: Prepared, scene: _Scene, cluster: Cluster, ctx: Context
    ) -> tuple[Detection, np.ndarray, float] | None:
        """`scene`: the cluster's points no earlier instance explains; `cluster`: all of them.

        Returns the detection, the mask of the scene points it explains, and the share of its
        template points within TIGHT_FIT point spacings of the scene.
        """
        tol = _tolerance(tpl, scene.spacing)
        best = self._pose(tpl, sprep, scene, tol)
        if best is None or best[0] < self.min_score:
            return None
        fit, t, rmse = best
        tpl_pts = np.asarray(tpl.prep.fine.points)
        moved = tpl_pts @ t[:3, :3].T + t[:3, 3]
        d_t, nn = scene.tree.query(moved, k=1, distance_upper_bound=tol)
        inl = np.isfinite(d_t)
        if scene.rgb is not None and tpl.prep.fine.has_colors():
            # Means of the matched points, not per-point gaps: texture and the fine copy's
            # averaged colours make single points differ while the surfaces agree.
            gap = np.abs(np.asarray(tpl.prep.fine.colors)[inl].mean(0) - scene.rgb[nn[inl]].mean(0)).max()
            if float(gap) > MAX_COLOUR_GAP:
                return None
        d_s, _ = cKDTree(moved).query(scene.pts, k=1, distance_upper_bound=1.5 * tol)
        explained = np.isfinite(d_s)
        coverage = float(explained.sum()) / max(1, len(scene.pts))
        # An isolated cluster this instance does not mostly explain is another object
        # (e.g. a red block the size of a board's corner); skip the check in merged clusters.
        isolated = len(scene.pts) == len(cluster.pts) and len(scene.pts) < 1.5 * len(tpl_pts)
        if isolated and coverage < self.min_coverage:
            return None
        if rmse > 0.75 * tol or not math.isfinite(rmse):
            return None
        ex = self._verify(tpl, scene, cluster, ctx, moved, inl, explained, coverage, tol)
        if ex is None:
            return None
        c = moved.mean(axis=0)
        det = Detection(
            tpl.name, t, ex.confidence, tpl.index, float(rmse), coverage, (float(c[0]), float(c[1]), float(c[2])),
            float(fit), ex.back,
        )
        # Closeness after a short polish at that distance: the pose above is fitted within a
        # voxel (7-10 mm for the big objects) and may sit a millimetre or two off.
        near = TIGHT_FIT * scene.spacing
        f_src = subsample(tpl_pts, FINE_POINTS)
        t_close = icp_point_to_plane(f_src, np.asarray(sprep.fine.points), sprep.fine_normals, sprep.fine_tree, t, near, 10)
        d_c, _ = scene.tree.query(tpl_pts @ t_close[:3, :3].T + t_close[:3, 3], k=1, distance_upper_bound=near)
        tight = float(np.isfinite(d_c).mean())
        # Most of what it explains must fit closely: a board laid over two red blocks of
        # different heights, a hammer over a saw's handle and a block fit only loosely.
        if tight < MIN_TIGHT * fit:
            return None
        return det, explained, tight

    def _pose(
        self, tpl: Template, sprep: Prepared, scene: _Scene, tol: float
    ) -> tuple[float, np.ndarray, float] | None:
        """The template's best pose in the cluster: (share of its points within `tol`, 4x4, rmse).

        Starts: consensus hypotheses plus principal-axis alignments (a flat or sparse view, a
        shiny wrench of 200 points, has too few distinctive descriptors for consensus). Cheap
        screening first, since ICP is most of the time: a few coarse iterations on the
        keypoints for every start; the full coarse stage for the best; the fine stage (on the
        half-voxel copies) only for those already near the acceptance score.
        """
        voxel = tpl.prep.voxel
        rng = np.random.default_rng(self.seed)
        corr = match_features(tpl.prep.feats, sprep.feats)
        s_down, t_down = np.asarray(tpl.prep.down.points), np.asarray(sprep.down.points)
        hyps = sample_consensus(s_down, t_down, corr, 1.5 * voxel, rng, max_iter=self.max_iter, keep=3)
        starts = [h[0] for h in hyps] + principal_alignments(tpl.frame, scene.frame)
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
            coarse.append((evaluate(tpl.prep.fine, scene.tree, t, tol)[0], t))
        coarse.sort(key=lambda c: -c[0])
        best: tuple[float, np.ndarray, float] | None = None
        f_src = subsample(np.asarray(tpl.prep.fine.points), FINE_POINTS)
        for k, (q, t) in enumerate(coarse):
            if q < self.min_score - FINE_GATE or (k > 0 and q < coarse[0][0] - FINE_TIE):
                continue
            t = icp_point_to_plane(
                f_src, np.asarray(sprep.fine.points), sprep.fine_normals, sprep.fine_tree, t, voxel, 30
            )
            fit, rmse = evaluate(tpl.prep.fine, scene.tree, t, tol)
            if best is None or fit > best[0]:
                best = (fit, t, rmse)
        if best is None and coarse:
            best = (coarse[0][0], coarse[0][1], float("inf"))
        return best

    def _verify(
        self, tpl: Template, scene: _Scene, cluster: Cluster, ctx: Context, moved: np.ndarray,
        inl: np.ndarray, explained: np.ndarray, coverage: float, tol: float,
    ) -> Explained | None:
        """The instance's two-way explanation (`verification.two_way`), None when it fails a
        test of where it lies: its surroundings, the support, free space, hiding."""
        # Around the instance, the scene must mostly be the instance: a small part's template
        # also fits on a patch of a bigger object (a screw on a red block's face). Of the
        # cluster's points only those in the gap-free pieces the instance lies on count (not a
        # block 2 cm away), and those an earlier instance explains (a fragment left over by
        # that instance, a patch of a planer's side, is not a nut of its own) unless this one
        # stands beside that one (`_beside`).
        claimed = bool(cluster.placed) and not self._beside(moved, scene.rgb, explained, coverage, cluster, ctx)
        if local_share(cluster, moved, 1.5 * tol, LOCAL_RADIUS * tpl.extent, claimed) < MIN_LOCAL_COVERAGE:
            return None
        # Template points under the support surface: the object would stand in the table
        # (half a hammer on a red block, the other half sunk in the turntable).
        if ctx.support is not None:
            sunk = float(((moved - ctx.support[0]) @ ctx.support[1] < -2.0 * tol).mean())
            if sunk > MAX_SUNK:
                return None
        # Template points the sensor should have seen (nothing in front of them) but did not:
        # a red block is half a board, the other half would lie where the camera sees through.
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
        ex = two_way(moved, inl, scene.pts, tol, None if ctx.free is None else ctx.free.view)
        if ex.confidence < MIN_CONFIDENCE or ex.size < MIN_SIZE:
            return None
        return ex


def _tolerance(tpl: Template, spacing: float) -> float:
    """Inlier distance (m): the keypoint spacing, but never below twice the scene's point
    spacing (sensor noise): small parts would otherwise score low for noise alone."""
    return max(tpl.prep.voxel, 2.0 * spacing)


#: Template points the fine stage and the closeness polish use (3000 points fix a rigid pose
#: as well as 6000).
FINE_POINTS = 3000


@dataclass(frozen=True)
class _Scene:
    """A cluster's remaining points as every template's hypotheses use them."""

    pts: np.ndarray
    rgb: np.ndarray | None
    pcd: Any
    tree: cKDTree
    #: Median point spacing (m).
    spacing: float
    frame: Frame


def _apart(a: np.ndarray, b: np.ndarray, support: tuple[np.ndarray, np.ndarray]) -> bool:
    """Two placed templates share no space: at most MAX_OVERLAP of either inside the other's."""
    return (
        inside_columns(a, b, support, OVERLAP_MARGIN) <= MAX_OVERLAP
        and inside_columns(b, a, support, OVERLAP_MARGIN) <= MAX_OVERLAP
    )
