"""Global point cloud registration without an initial guess (paper 3.4).

Pipeline: voxel downsampling -> normals -> local descriptors (FPFH, or colour-aware FPFH), the
preparation in `perception.prepared` -> feature correspondences (both directions) -> sample consensus on 3-point samples with an
edge-length prefilter (SAC-IA/RANSAC, vectorised, seeded numpy Generator) -> best hypotheses
scored on the clouds -> multi-scale point-to-plane ICP. Deterministic for a seed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from domains.errors import RegistrationError
from perception.clouds import voxel_down
from perception.consensus import match_features, same_pose, sample_consensus
from perception.icp import (
    evaluate,
    icp_point_to_plane,
    pose_gap,
    reach,
    subsample,
    tolerance,
)
from perception.kdtree import KDTree, LazyNormals
from perception.overlap import chamfer, decisive, overlap

# The preparation's names are the registration's public API too (other modules import them here).
from perception.prepared import (  # noqa: F401
    MIN_KEYPOINTS,
    MIN_POINTS,
    Prepared,
    choose_voxel,
    clean_pcd,
    occupied_voxels,
    point_spacing,
    points_colours,
    prepare,
    to_pcd,
    without_isolated,
)

#: A registration counts as a confident alignment from this fitness on (and rmse < voxel).
CONFIDENT_FITNESS = 0.3


#: An alternative this close to the winner's score (of 1) makes a registration ambiguous.
AMBIGUITY = 0.02


@dataclass(frozen=True)
class Alternative:
    """Another pose a registration considered, with its overlap score (see `Registration.score`)."""

    transform: np.ndarray
    score: float


@dataclass(frozen=True)
class Registration:
    """Result of registering a source cloud onto a target cloud."""

    #: (4, 4) homogeneous transform mapping source points into the target frame.
    transform: np.ndarray
    #: Share of source points with a target point within `voxel` after alignment, in [0, 1].
    fitness: float
    #: RMS distance (m) of those inlier pairs.
    inlier_rmse: float
    #: Voxel size (m) the registration worked at (given or chosen from the data).
    voxel: float = 0.0
    #: Alternative solutions (transform, fitness), best first, distinct from `transform` and
    #: each other: symmetric parts have several equally good ones.
    candidates: tuple[tuple[np.ndarray, float], ...] = field(default=())
    #: Share of target points with a source point within `voxel` after alignment, in [0, 1].
    coverage: float = 0.0
    #: Overlap of the result at the data's resolution (`perception.overlap.Overlap.score`):
    #: geometric mean of the shares of source and target explained within two point
    #: spacings, weighted by colour agreement where both clouds have colour; in [0, 1].
    score: float = 0.0
    #: Other poses with their `score`, best first: where one is nearly as good (`ambiguous`),
    #: the data do not decide between them (a symmetric box, a slide along a plain face).
    alternatives: tuple[Alternative, ...] = field(default=())

    @property
    def ambiguous(self) -> bool:
        """Whether an alternative explains the data within AMBIGUITY of this result's score."""
        return bool(self.alternatives) and self.alternatives[0].score >= self.score - AMBIGUITY

    @property
    def confident(self) -> bool:
        """Whether this is a trustworthy alignment (fitness and rmse thresholds)."""
        return self.fitness >= CONFIDENT_FITNESS and self.inlier_rmse < max(self.voxel, 1e-9)


# ----------------------------------------------------------------------------- refinement


def _fine_icp(src: Prepared, tgt: Prepared, init: np.ndarray, voxel: float) -> np.ndarray:
    """Point-to-plane ICP at one voxel of (at most FINE_POINTS of) the fine source onto the
    fine target: first converged with FINE_PRE_POINTS strided points (cheap steps), then
    finished with all: the same fixed point, most of the steps at a fraction of the cost.
    When the polish follows (data finer than the voxel), the first part only: it does the rest."""
    pts = subsample(np.asarray(src.fine.points), FINE_POINTS)
    kw = tolerance(np.asarray(src.down.points), voxel, FINE_TOL)
    tgt_pts, tree, t = np.asarray(tgt.fine.points), tgt.fine_tree, init
    if 2 * FINE_PRE_POINTS < len(pts):
        sub = subsample(pts, FINE_PRE_POINTS)
        t = icp_point_to_plane(sub, tgt_pts, tgt.fine_lazy_normals, tree, t, 1.0 * voxel, 30, **kw)
        if _polishes(src, tgt, voxel):
            return t
    return icp_point_to_plane(pts, tgt_pts, tgt.fine_lazy_normals, tree, t, 1.0 * voxel, 30, **kw)


def _polishes(src: Prepared, tgt: Prepared, voxel: float) -> bool:
    """Whether `_polish` refines at all: the data are finer than the fine stage's scale, and
    their noise does not set the first scale. Raw points matched within their own noise bias
    the fit (crops of a real stereo scan, 0.9 mm apart, one with 2 mm noise: 1-2 mm off, 0.5-1
    mm without); the finish's voxel averages (at voxel/4, voxel/8) serve such data better."""
    first = POLISH_SPACINGS[0] * max(src.spacing, tgt.spacing)
    finest = _data_scale(src, tgt, POLISH_SPACINGS[-1], POLISH_NOISE)
    return finest < 0.5 * voxel and POLISH_NOISE * math.hypot(src.noise, tgt.noise) <= first


def _data_scale(src: Prepared, tgt: Prepared, spacings: float, sigmas: float) -> float:
    """A distance (m) at the data's resolution: `spacings` point spacings of the sparser cloud,
    but no less than `sigmas` times both clouds' noise together (matching within less than
    the noise truncates the residuals and biases the fit: 2 mm noise on a 0.9 mm-spaced scan)."""
    return max(spacings * max(src.spacing, tgt.spacing), sigmas * math.hypot(src.noise, tgt.noise), 1e-6)


def register(
    source: object,
    target: object,
    *,
    voxel: float | None = None,
    seed: int = 0,
    descriptor: str = "auto",
    max_iter: int = 100_000,
    rank: str = "source",
) -> Registration:
    """Register `source` onto `target` (any cloud form: docs/formats.md, "Point clouds") with no initial guess.

    voxel: working resolution in metres (chosen from the data when None). rank: how candidate
    alignments are compared: "source" (share of source explained: a part in a larger scene)
    or "both" (geometric mean with the share of target explained: when the target is the
    part's own, possibly small, visible patch).
    """
    if rank not in RANKS:
        raise RegistrationError(f"unknown rank {rank!r}; known: {', '.join(RANKS)}")
    src_c = without_isolated(clean_pcd(source, "source"))
    tgt_c = without_isolated(clean_pcd(target, "target"))
    if voxel is None:
        voxel = choose_voxel(np.asarray(src_c.points), np.asarray(tgt_c.points))
    if not (voxel > 0 and math.isfinite(voxel)):
        raise RegistrationError(f"voxel must be a positive length in metres; got {voxel}")
    if descriptor == "auto":  # the print on a face where both clouds have colour
        descriptor = "fpfh-texture" if src_c.has_colors() and tgt_c.has_colors() else "fpfh"
    src, tgt = prepare(src_c, voxel, descriptor), prepare(tgt_c, voxel, descriptor)
    return register_prepared(src, tgt, seed=seed, max_iter=max_iter, rank=rank)


RANKS = ("source", "both")


def _coverage(tgt_pts: np.ndarray, src_tree: KDTree, t: np.ndarray, dist: float) -> float:
    """Share of target points with a moved source point within `dist` (the target taken back
    into the source frame: the same distances, and the source's tree serves every pose)."""
    d, _ = src_tree.query((tgt_pts - t[:3, 3]) @ t[:3, :3], distance_upper_bound=dist)
    return float(np.isfinite(d).mean())


def _principal_flips(pts: np.ndarray) -> list[np.ndarray]:
    """Half turns (4x4, source frame) about the three principal axes through the centroid."""
    c = pts.mean(axis=0)
    _, _, vt = np.linalg.svd(pts - c, full_matrices=False)
    out = []
    for a in vt:
        r = 2.0 * np.outer(a, a) - np.eye(3)  # rotation by pi about unit axis a
        f = np.eye(4)
        f[:3, :3] = r
        f[:3, 3] = c - r @ c
        out.append(f)
    return out


#: Coarse ICP (run on every candidate) uses at most this many evenly strided source points.
COARSE_POINTS = 300
#: Coarse ICP stops once a step moves no source point by more than this share of a voxel:
#: it only has to land in the right basin, the fine stage does the rest.
COARSE_TOL = 0.01
#: ... and takes at most this many steps per scale.
COARSE_ITERS = 15
#: The fine stage (the best coarse candidate and near-ties) uses at most this many source
#: points and stops once a step moves no point by more than this share of a voxel.
FINE_POINTS = 6000
FINE_TOL = 0.005
#: ... after converging on this many strided points first.
FINE_PRE_POINTS = 500


def _coarse_refiner(
    src: Prepared, tgt: Prepared, voxel: float
) -> Callable[[np.ndarray], np.ndarray | None]:
    """Two-scale (2 voxels, 1 voxel) point-to-plane ICP on the downsampled clouds, cheap.

    The returned function gives None for a start that, after the 2-voxel stage, lies within
    half a voxel of one refined before (same basin: the rest would repeat that work).
    """
    pts = np.asarray(src.down.points)
    sub = subsample(pts, COARSE_POINTS)
    centre = np.append(pts.mean(axis=0), 1.0)
    arm = reach(pts, voxel)
    tol = tolerance(pts, voxel, COARSE_TOL)
    t_pts, t_nrm, tree = np.asarray(tgt.down.points), np.asarray(tgt.down.normals), tgt.down_tree
    seen: list[np.ndarray] = []

    def refine(init: np.ndarray) -> np.ndarray | None:
        t = icp_point_to_plane(sub, t_pts, t_nrm, tree, init, 2.0 * voxel, COARSE_ITERS, **tol)
        for u in seen:
            angle, shift = pose_gap(t, u, centre)
            if shift + angle * arm < 0.5 * voxel:
                return None
        seen.append(t)
        return icp_point_to_plane(sub, t_pts, t_nrm, tree, t, 1.0 * voxel, COARSE_ITERS, **tol)

    return refine


#: The finishing refinement goes on to half the scale while both clouds get at least this many
#: times more points from it: up to 4x on a surface, so the data resolve that scale (a dense
#: scan registered at a voxel chosen for its features; a model sampled near the voxel stops).
FINISH_GROWTH = 3.2
#: ... for at most this many halvings (voxel/4, voxel/8): crops of a real 1.2 m stereo scene
#: 20-70 mm -> 0.2-1.2 mm off at a 65-70 mm voxel (4.7-5.3 -> 0.9-1.2 mm at 37 mm); a third
#: halving cost twice both together and gained nothing.
FINISH_LEVELS = 2
#: ... with at most this many source points per scale.
FINISH_POINTS = 6000


def _finish(src: Prepared, tgt: Prepared, t: np.ndarray, voxel: float) -> np.ndarray:
    """The winner refined by point-to-plane ICP at voxel/4, voxel/8 while the full clouds are
    that much finer than the fine stage's voxel/2: the registration voxel is chosen for the
    features (1/30 of the diagonal) and would bound the accuracy of a dense scan by it.
    Returns `t` itself (the same object) when nothing is refined or the refinement moved the
    source by more than two voxels (out of the basin the registration found)."""
    fine = np.asarray(src.fine.points)
    n_src, n_tgt = len(fine), len(tgt.fine.points)
    out, scale = t, voxel / 2.0
    for _ in range(FINISH_LEVELS):
        # A downsampled cloud has at most the full cloud's points: most rig models stop here,
        # before any downsampling.
        if len(src.full.points) < FINISH_GROWTH * n_src or len(tgt.full.points) < FINISH_GROWTH * n_tgt:
            break
        scale /= 2.0
        s_down, t_down = voxel_down(src.full, scale), voxel_down(tgt.full, scale)
        if len(s_down.points) < FINISH_GROWTH * n_src or len(t_down.points) < FINISH_GROWTH * n_tgt:
            break
        n_src, n_tgt = len(s_down.points), len(t_down.points)
        t_pts = np.asarray(t_down.points)
        t_tree = KDTree(t_pts)
        pts = subsample(np.asarray(s_down.points), FINISH_POINTS)
        # Normals only where the source reaches (a dense scene's crop: 1/10 of its points).
        out = icp_point_to_plane(
            pts, t_pts, LazyNormals(len(t_pts), 3.0 * scale, 30), t_tree, out, 2.0 * scale, 30,
            **tolerance(pts, scale, FINE_TOL),
        )
    if out is t:
        return t
    angle, shift = pose_gap(out, t, np.append(fine.mean(axis=0), 1.0))
    return out if shift + angle * reach(fine, voxel) <= 2.0 * voxel else t


#: The winner is polished at the data's own resolution: point-to-plane ICP within these many
#: point spacings (of the sparser full cloud), each scale only when finer than the stages before.
POLISH_SPACINGS = (4.0, 2.0)
#: ...but never within less than this many times the noise (see `_data_scale`)...
POLISH_NOISE = 3.0


def _polish(
    src: Prepared, tgt: Prepared, t: np.ndarray, voxel: float,
    points: int = FINISH_POINTS, scales: tuple[float, ...] = POLISH_SPACINGS,
) -> np.ndarray:
    """`t` refined on (at most `points` of) the full source within a few point spacings
    (`scales`) of the full target: the earlier stages match within a voxel (1/30 of the
    size), which bounds the accuracy of a dense scan by it. Returns `t` itself when the data
    are no finer than that."""
    pts = subsample(np.asarray(src.full.points), points)
    tgt_pts, out, done = np.asarray(tgt.full.points), t, math.inf
    if not _polishes(src, tgt, voxel):
        return t
    for k in scales:
        dist = _data_scale(src, tgt, k, POLISH_NOISE)
        if dist >= min(done, 0.5 * voxel):
            continue
        done = dist
        out = icp_point_to_plane(
            pts, tgt_pts, tgt.full_lazy_normals, tgt.full_tree, out, dist, 30, **tolerance(pts, dist, FINE_TOL)
        )
    return out


@dataclass(frozen=True)
class _Candidate:
    """A refined hypothesis: pose, fitness and rmse at the voxel, coverage (-1: not computed),
    the quality it was ranked by, and whether it had the fine stage."""

    transform: np.ndarray
    fitness: float
    rmse: float
    coverage: float
    quality: float
    fined: bool


#: The best candidates by quality (within FINAL_MARGIN of the first, at most FINAL_CANDIDATES)
#: are polished at the data's resolution and ranked by their overlap there: at a voxel (1/30
#: of the size) a box turned end for end or slid along a face explains as much as the truth.
FINAL_CANDIDATES = 3
FINAL_MARGIN = 0.1
#: ...polished on at most this many source points (the winner then on FINISH_POINTS).
RANK_POINTS = 1500
#: Distance (point spacings of the sparser cloud, or times the noise) of that overlap.
SCORE_SPACINGS = 2.0
SCORE_NOISE = 2.5


def _decide(src: Prepared, tgt: Prepared, ranked: list[_Candidate], voxel: float) -> Registration:
    """The registration from candidates ranked best first: the first few polished and re-ranked
    by their overlap at the data's resolution, the rest as alternatives with their overlap."""
    s_pts, t_pts = np.asarray(src.full.points), np.asarray(tgt.full.points)
    s_rgb = np.asarray(src.full.colors) if src.full.has_colors() else None
    t_rgb = np.asarray(tgt.full.colors) if tgt.full.has_colors() else None
    dist = _data_scale(src, tgt, SCORE_SPACINGS, SCORE_NOISE)

    def score(t: np.ndarray) -> float:
        return overlap(s_pts, t_pts, src.full_tree, tgt.full_tree, t, dist, s_rgb, t_rgb).score

    contenders = [c for c in ranked[:FINAL_CANDIDATES] if c.quality >= ranked[0].quality - FINAL_MARGIN]
    # Rivals are compared after a polish on fewer points; the winner then gets all of them.
    points = FINISH_POINTS if len(contenders) == 1 else RANK_POINTS
    finals: list[tuple[float, _Candidate]] = []
    for c in contenders:
        t = c.transform if c.fined else _fine_icp(src, tgt, c.transform, voxel)
        t = _polish(src, tgt, _finish(src, tgt, t, voxel), voxel, points)
        if all(not same_pose(t, f.transform, voxel) for _, f in finals):
            finals.append((score(t), _Candidate(t, c.fitness, c.rmse, -1.0, c.quality, True)))
    finals.sort(key=lambda f: -f[0])
    # Within AMBIGUITY of each other, the residuals at the same distance of the points the poses
    # disagree on decide: they see what a share does not (the nozzle of a bottle turned about
    # its axis, a board's peg hole), without the bulk's noise (`overlap.decisive`).
    ties = [f for f in finals if f[0] >= finals[0][0] - AMBIGUITY]
    if len(ties) > 1:
        costs = decisive(s_pts, t_pts, src.full_tree, tgt.full_tree, [f[1].transform for f in ties], dist)
        order = sorted(range(len(ties)), key=lambda i: costs[i])
        finals = [ties[i] for i in order] + finals[len(ties):]
    best_score, best = finals[0]
    t = best.transform
    if points < FINISH_POINTS:
        t = _polish(src, tgt, t, voxel, FINISH_POINTS, POLISH_SPACINGS[-1:])
        best_score = score(t)
    fit, rmse = evaluate(src.fine, tgt.fine_tree, t, voxel)
    best = _Candidate(t, fit, rmse, -1.0, best.quality, True)
    others = [f for f in finals[1:]] + [(score(c.transform), c) for c in ranked[len(finals):]]
    alts: list[Alternative] = []
    cands: list[tuple[np.ndarray, float]] = []
    for sc, c in others:
        if all(not same_pose(c.transform, u, voxel) for u in [best.transform, *[a.transform for a in alts]]):
            alts.append(Alternative(c.transform, sc))
            cands.append((c.transform, c.fitness))
    alts.sort(key=lambda a: -a.score)
    cov = _coverage(np.asarray(tgt.fine.points), src.fine_tree, best.transform, voxel)
    return Registration(
        best.transform, best.fitness, best.rmse, voxel, tuple(cands), cov, best_score, tuple(alts)
    )


def register_prepared(
    src: Prepared,
    tgt: Prepared,
    *,
    seed: int = 0,
    max_iter: int = 100_000,
    keep: int = 6,
    rank: str = "source",
) -> Registration:
    """Register two already prepared clouds (same voxel); see `register`."""
    voxel = src.voxel
    rng = np.random.default_rng(seed)
    src_pts, tgt_pts = np.asarray(src.down.points), np.asarray(tgt.down.points)
    corr = match_features(src.feats, tgt.feats)
    hyps = sample_consensus(src_pts, tgt_pts, corr, 1.5 * voxel, rng, max_iter=max_iter, keep=keep)
    coarse_icp = _coarse_refiner(src, tgt, voxel)
    down_tree = tgt.down_tree

    def coarse_quality(t: np.ndarray) -> float:
        q = evaluate(src.down, down_tree, t, voxel)[0]
        return math.sqrt(q * _coverage(tgt_pts, src.down_tree, t, voxel)) if rank == "both" else q

    # Coarse ICP for every hypothesis with at least half the best one's consensus.
    top = hyps[0][1] if hyps else 0
    coarse: list[tuple[float, np.ndarray]] = []
    for t0, count in hyps:
        if count >= 0.5 * top and (t := coarse_icp(t0)) is not None:
            coarse.append((coarse_quality(t), t))
    coarse.sort(key=lambda c: -c[0])
    # Nearly symmetric shapes (a board with small holes) look alike after a half turn about a
    # principal axis; feature consensus often finds only one of the two: try the others too.
    if coarse:
        for flip in _principal_flips(src_pts):
            if (t := coarse_icp(coarse[0][1] @ flip)) is not None:
                coarse.append((coarse_quality(t), t))
        coarse.sort(key=lambda c: -c[0])
        coarse = [c for i, c in enumerate(coarse) if all(not same_pose(c[1], d[1], voxel) for d in coarse[:i])]
    fine_tree, fine_src = tgt.fine_tree, src.fine
    scored: list[_Candidate] = []
    fine_tgt = np.asarray(tgt.fine.points)
    fine_src_pts = np.asarray(fine_src.points)
    best_coarse = coarse[0][0] if coarse else 0.0
    for k, (q0, t) in enumerate(coarse):
        fined = k == 0 or q0 >= best_coarse - 0.02  # near-ties all get the fine stage
        if fined:
            t = _fine_icp(src, tgt, t, voxel)
        fit, rmse = evaluate(fine_src, fine_tree, t, voxel)
        # Coverage is only needed to rank by it; otherwise only the winner's is reported.
        cov = _coverage(fine_tgt, src.fine_tree, t, voxel) if rank == "both" else -1.0
        q = fit if rank == "source" else math.sqrt(fit * cov)
        scored.append(_Candidate(t, fit, rmse, cov, q, fined))
    if not scored:
        return Registration(np.eye(4), 0.0, float("inf"), voxel)
    # Best quality; near-ties (within 0.01, e.g. a board turned by 180 degrees) are decided by
    # a truncated two-way chamfer at half the voxel, which sees holes and small features.
    top_q = max(c.quality for c in scored)
    ties = [c for c in scored if c.quality >= top_q - 0.01]
    if len(ties) > 1:
        ties.sort(key=lambda c: chamfer(fine_src_pts, fine_tgt, src.fine_tree, fine_tree, c.transform, 0.5 * voxel))
    rest = sorted((c for c in scored if c.quality < top_q - 0.01), key=lambda c: -c.quality)
    return _decide(src, tgt, ties + rest, voxel)
