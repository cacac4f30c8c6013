"""Object recognition in a scene cloud from several templates per object (paper 3.2).

Pipeline: points above the supporting plane (turntable/table) -> Euclidean clusters ->
normals (10 nearest neighbours for the scored clouds) -> keypoints by uniform (voxel)
downsampling at a density set by each object's size -> colour-aware FPFH -> correspondences
-> sample-consensus grouping of geometrically consistent correspondences -> ICP ->
verification (share of template points explained, inlier RMSE, colour agreement, share of the
cluster explained) -> several instances per object by removing what a detection explains.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import open3d as o3d
from scipy import ndimage
from scipy.spatial import cKDTree

from domains.errors import RecognitionError
from perception.registration import (
    Prepared,
    clean_pcd,
    evaluate,
    match_features,
    point_spacing,
    prepare,
    refine_icp,
    sample_consensus,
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
#: Largest difference (rgb, [0,1]) of the mean colours of matched template and scene points.
MAX_COLOUR_GAP = 0.12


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
    tree: cKDTree = field(repr=False)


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
            for i, cloud in enumerate(views):
                pcd = clean_pcd(cloud, f"template {name!r}[{i}]")
                pts = np.asarray(pcd.points)
                extent = float(np.linalg.norm(pts.max(0) - pts.min(0)))
                voxel = object_voxel(pts)
                prep = prepare(pcd, voxel, descriptor)
                col = np.asarray(pcd.colors).mean(0) if pcd.has_colors() else None
                self._templates.append(
                    _Template(name, i, prep, extent, col, prep.fine_tree)
                )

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
        free = None if viewpoint is None else _FreeSpace(pts, np.asarray(viewpoint, dtype=np.float64))
        above = _above_support(pts, self.seed)
        pts, rgb = pts[above], (rgb[above] if rgb is not None else None)
        if len(pts) < 10:
            return []
        spacing = point_spacing(pts)
        out: list[Detection] = []
        for cluster in _clusters(pts, spacing):
            out.extend(self._in_cluster(pts[cluster], None if rgb is None else rgb[cluster], free))
        out.sort(key=lambda d: -d.score * (0.5 + 0.5 * d.coverage))
        return out

    # ------------------------------------------------------------------ per cluster

    def _in_cluster(
        self, pts: np.ndarray, rgb: np.ndarray | None, free: _FreeSpace | None
    ) -> list[Detection]:
        found: list[Detection] = []
        remaining = np.ones(len(pts), dtype=bool)
        for _ in range(4):  # at most a few instances share one cluster
            idx = np.flatnonzero(remaining)
            if len(idx) < 30:
                break
            best = self._best(pts[idx], None if rgb is None else rgb[idx], len(pts), free)
            if best is None:
                break
            det, explained = best
            found.append(det)
            remaining[idx[explained]] = False
        return found

    def _best(
        self, pts: np.ndarray, rgb: np.ndarray | None, cluster_size: int, free: _FreeSpace | None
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
            res = self._match(tpl, sprep, scene_tree, pts, rgb, cluster_size, free, spacing)
            if res is None:
                continue
            det, explained = res
            quality = det.score * (0.5 + 0.5 * det.coverage)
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
        cluster_size: int,
        free: _FreeSpace | None,
        spacing: float,
    ) -> tuple[Detection, np.ndarray] | None:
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
        best: tuple[float, np.ndarray, float] | None = None
        for t0, _ in hyps:
            t = refine_icp(tpl.prep, sprep, t0, voxel)
            fit, rmse = evaluate(tpl.prep.fine, scene_tree, t, tol)
            if best is None or fit > best[0]:
                best = (fit, t, rmse)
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
        isolated = len(pts) == cluster_size and len(pts) < 1.5 * len(tpl_pts)
        if isolated and coverage < self.min_coverage:
            return None
        if rmse > 0.75 * tol or not math.isfinite(rmse):
            return None
        # Around the instance, the scene must mostly be the instance: a small part's template
        # also fits on a patch of a bigger object (a screw on a red block's face).
        local = np.linalg.norm(pts - moved.mean(axis=0), axis=1) < LOCAL_RADIUS * tpl.extent
        if local.sum() >= 10 and float(explained[local].mean()) < MIN_LOCAL_COVERAGE:
            return None
        # Template points the sensor should have seen (nothing in front of them) but did not:
        # a red block is half a board, the other half would lie where the camera sees through.
        if free is not None and free.violations(moved[~inl], tol) > MAX_FREE_SPACE * len(moved):
            return None
        c = moved.mean(axis=0)
        det = Detection(
            tpl.name, t, float(fit), tpl.index, float(rmse), coverage, (float(c[0]), float(c[1]), float(c[2]))
        )
        return det, explained


class _FreeSpace:
    """Line-of-sight test against a whole scene seen from `viewpoint`."""

    def __init__(self, pts: np.ndarray, viewpoint: np.ndarray) -> None:
        rel = pts - viewpoint
        self.range = np.linalg.norm(rel, axis=1)
        self.view = viewpoint
        self.tree = cKDTree(rel / np.maximum(self.range, 1e-9)[:, None])
        # Angular spacing of the scene's rays: a few of it is "the same ray".
        self.step = 3.0 * point_spacing(pts) / max(float(np.median(self.range)), 1e-6)

    def violations(self, pts: np.ndarray, margin: float) -> int:
        """How many of `pts` lie in space the sensor saw through (a return behind, none before)."""
        if len(pts) == 0:
            return 0
        rel = pts - self.view
        r = np.linalg.norm(rel, axis=1)
        hits = self.tree.query_ball_point(rel / np.maximum(r, 1e-9)[:, None], self.step)
        count = 0
        for ri, h in zip(r, hits, strict=True):
            # Seen through: the sensor measured something farther along this ray and nothing
            # nearer. A ray without any return (dropout, sky) is no evidence either way.
            if h:
                rng = self.range[h]
                if float(rng.min()) > ri - margin and float(rng.max()) > ri + margin:
                    count += 1
        return count


def object_voxel(pts: np.ndarray) -> float:
    """Keypoint spacing (m) for an object: 1/25 of its diagonal, no finer than 1.5x the spacing."""
    diag = float(np.linalg.norm(pts.max(0) - pts.min(0)))
    return max(diag / 25.0, 1.5 * point_spacing(pts), 1e-4)


def _above_support(
    pts: np.ndarray, seed: int, dist: float = 0.006, min_support_m: float = 0.2
) -> np.ndarray:
    """Mask of the points standing on the support surface(s): desk, then turntable top.

    Repeatedly fits the dominant plane (seeded RANSAC), keeps the points on its occupied side
    that project onto the plane's own footprint, and stops when no plane holds a quarter of
    what is left. A support surface spans at least `min_support_m` (the turntable is 0.32 m
    across); all points are kept when there is none (an object-only cloud).
    """
    rng = np.random.default_rng(seed)
    keep = np.ones(len(pts), dtype=bool)
    normal: np.ndarray | None = None
    for _ in range(3):
        idx = np.flatnonzero(keep)
        if len(idx) < 50:
            break
        plane = _fit_plane(pts[idx], rng, dist)
        if plane is None:
            break
        c, nrm, inl = plane
        if normal is not None and abs(float(nrm @ normal)) < 0.95:
            break  # a wall or an object's face, not another support surface
        if _span(pts[idx][inl], nrm) < min_support_m:
            break  # an object's flat face (a board's top), not a table or turntable
        normal = nrm
        signed = (pts[idx] - c) @ nrm
        over = _over_footprint(pts[idx], pts[idx][inl], c, nrm)
        up = (signed > dist) & over
        down = (signed < -dist) & over
        side = up if up.sum() >= down.sum() else down
        keep[:] = False
        keep[idx[side]] = True
    return keep


def _span(plane_pts: np.ndarray, n: np.ndarray) -> float:
    """Smaller of the plane points' two in-plane extents (5-95 percentile), m."""
    a = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)
    ext = [float(np.subtract(*np.percentile(plane_pts @ v, [95, 5]))) for v in (a, b)]
    return min(ext)


def _fit_plane(
    pts: np.ndarray, rng: np.random.Generator, dist: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(centroid, unit normal, inlier mask) of the dominant plane, or None (< 25% inliers)."""
    sub = pts[rng.choice(len(pts), size=min(len(pts), 20000), replace=False)]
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
    a = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(n, a)

    def cells(p: np.ndarray) -> np.ndarray:
        q = p - c
        return np.floor(np.stack([q @ a, q @ b], axis=1) / cell).astype(np.int64)

    occ = cells(plane_pts)
    lo = occ.min(0) - 1
    shape = occ.max(0) - lo + 2
    grid = np.zeros(tuple(shape), dtype=bool)
    grid[occ[:, 0] - lo[0], occ[:, 1] - lo[1]] = True
    # Close small gaps (objects hide the plane under them; missing depth leaves holes).
    grid = ndimage.binary_fill_holes(ndimage.binary_closing(grid, iterations=3))
    q = cells(pts) - lo
    inside = (q >= 0).all(1) & (q < shape).all(1)
    out = np.zeros(len(pts), dtype=bool)
    out[inside] = grid[q[inside, 0], q[inside, 1]]
    return out


def _clusters(pts: np.ndarray, spacing: float) -> list[np.ndarray]:
    """Euclidean clusters (index arrays, largest first) with a gap of ~4 point spacings."""
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    labels = np.asarray(pcd.cluster_dbscan(eps=max(4.0 * spacing, 0.004), min_points=5))
    out = [np.flatnonzero(labels == k) for k in range(int(labels.max()) + 1)] if len(labels) else []
    out = [c for c in out if len(c) >= 30]
    out.sort(key=lambda c: -len(c))
    return out
