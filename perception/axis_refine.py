"""A symmetric part's turn about its axis, refined on its visible patch (paper 3.4: the state
"that reflects the actual rotation").

A symmetric part's turn is fixed only by small features (a square head, a nut's flats, a
screw's slot): multi-start ICP about the axis (`refine_about_axis`), then, where ICP cannot
tell the turn, a scan of a turn-weighted cost (`scan_turn`). Also the axis geometry the
state search shares (`axis_motion`, `patch_in_model`, `axis_angle`, `unit`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from domains.catalogue import Symmetry
from perception.icp import icp_point_to_plane, subsample
from perception.kdtree import KDTree
from perception.prepared import Prepared

#: Starts over one symmetry sector of the final refinement about a symmetric part's axis.
REFINE_STARTS = 12
#: Two-sided score gain (of 1) another start needs over the first to be taken.
REFINE_MARGIN = 0.02
#: Weight (per matched point, in units of the ICP distance squared) of the pull to the start's turn.
REFINE_TURN_WEIGHT = 1.0
#: Turn scan after the refinement (see `scan_turn`): scan step (deg), half-width (deg) of the
#: parabola fitted about the minimum, and the rise over it (of its lowest cost) that shows the
#: data resolve the turn (a slotted screw head at 0.5 m: 0.2-0.35; a square head: ~3; a plain
#: cylinder: ~0).
TURN_SCAN_STEP_DEG = 1.0
TURN_FIT_HALF_DEG = 12.0
TURN_FIT_RISE = 0.1
#: ... and that rise over the scatter of the costs about the parabola: a basin no deeper than
#: this many times its own noise is not trusted (recorded screw turns: 6.3-8.4 where the scan
#: was right at 0.5 m, 4.6-4.9 where it went wrong at 0.7 m).
TURN_FIT_SNR = 5.5
#: Mean turn (deg) by which the refinement's ICP moves its starts below which the turn is
#: scanned for (a slotted screw head: 0.2-0.8; a nut: 1.3-7; a square bolt head: 5-19).
TURN_ICP_PULL_DEG = 1.0


def axis_motion(symmetry: Symmetry, turn: float, slide: float = 0.0) -> np.ndarray:
    """(4,4) turn (rad) about and slide (m) along the symmetry axis, in the part's own frame."""
    a, p = unit(symmetry.axis), np.asarray(symmetry.point, dtype=np.float64)
    m = np.eye(4)
    m[:3, :3] = axis_angle(a, turn)
    m[:3, 3] = p - m[:3, :3] @ p + slide * a
    return m


def patch_in_model(
    x: np.ndarray, t_asm_ref: np.ndarray, state: np.ndarray, f_p: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(pose of the part model in assembled coordinates at `state`, patch `x` in model coordinates)."""
    pose = t_asm_ref @ state @ np.linalg.inv(f_p)
    inv = np.linalg.inv(pose)
    return pose, x @ inv[:3, :3].T + inv[:3, 3]


def _align_axis(state: np.ndarray, symmetry: Symmetry, axis: np.ndarray) -> np.ndarray:
    """`state` turned (about the part's own axis point) so that its symmetry axis is `axis`."""
    a = unit(symmetry.axis)
    cur = state[:3, :3] @ a
    w = np.cross(cur, axis)
    s, c = float(np.linalg.norm(w)), float(cur @ axis)
    if s < 1e-12:
        return state
    r = axis_angle(w / s, math.atan2(s, c))
    p = state[:3, :3] @ np.asarray(symmetry.point, dtype=np.float64) + state[:3, 3]
    m = np.eye(4)
    m[:3, :3] = r
    m[:3, 3] = p - r @ p
    return m @ state


def refine_about_axis(
    model: Prepared,
    patch: np.ndarray,
    t_asm_ref: np.ndarray,
    f_p: np.ndarray,
    state: np.ndarray,
    symmetry: Symmetry,
    voxel: float,
    keep_axis: np.ndarray | None,
    span: float | None = None,
) -> np.ndarray:
    """Refine `state` on the part's visible patch from several turns about its symmetry axis.

    A symmetric part's turn about its axis is fixed only by small features (a square head, the
    flats of a nut, a screw's slot): one ICP run from the registration stops in whichever
    local minimum is nearest. Starts over the symmetry sector (about the part's axis), ICP of
    the patch onto the part model from each, lowest truncated point-to-plane cost wins.
    keep_axis: the axis direction (reference frame) the demonstrated action keeps (turn about,
    slide along it): the state is aligned to it and ICP is restricted to the turn about the
    axis plus translation; None: a full 6-DoF ICP. model: the part model prepared at `voxel`.
    span: the turns (rad) the starts cover, centred on `state`'s (None: one symmetry sector).
    """
    m_pts, m_nrm = np.asarray(model.fine.points), model.fine_normals
    tree = model.fine_tree
    x = subsample(np.asarray(patch, dtype=np.float64)[:, :3], 3000)
    if keep_axis is not None:
        state = _align_axis(state, symmetry, keep_axis)
    # The axis in model coordinates (the correction below acts on model coordinates).
    a_m = f_p[:3, :3] @ unit(symmetry.axis)
    sector = 2.0 * math.pi / max(1, symmetry.order)
    if span is not None:
        sector = min(span, sector)
    best: tuple[float, np.ndarray] | None = None
    pulled: list[float] = []  # how far ICP turned each start (rad)
    for k in range(REFINE_STARTS):
        turn = sector * (k / REFINE_STARTS - 0.5) if k else 0.0
        pose, local = patch_in_model(x, t_asm_ref, state @ axis_motion(symmetry, turn), f_p)
        c = np.eye(4)
        for dist in (2.0 * voxel, voxel):
            c = axis_icp(local, m_pts, m_nrm, tree, c, dist, 30, a_m if keep_axis is not None else None,
                     REFINE_TURN_WEIGHT)
        moved = local @ c[:3, :3].T + c[:3, 3]
        if k:
            pulled.append(abs(_turn_about(c[:3, :3], a_m)))
        cost = _two_sided_cost(moved, m_pts, m_nrm, tree, voxel)
        # Another turn must explain the patch clearly better than the start: where the
        # feature fixing the turn is too small for the data (a 3 mm slot) the cost is flat.
        if best is None or cost < best[0] - REFINE_MARGIN:
            refined = pose @ np.linalg.inv(c)
            best = (cost, np.linalg.inv(t_asm_ref) @ refined @ f_p)
    assert best is not None
    # Where point-to-plane ICP pulls the starts towards a turn (a square head, a nut's flats)
    # its choice stands; where it leaves them where they were (a round head with a slot: the
    # turn's signal drowns in the shank's and the top's noise), the turn is scanned for.
    if keep_axis is None or TURN_SCAN_STEP_DEG <= 0 or not pulled or (
            float(np.mean(pulled)) > math.radians(TURN_ICP_PULL_DEG)):
        return best[1]
    turned = scan_turn(m_pts, m_nrm, tree, x, t_asm_ref, f_p, best[1], symmetry, voxel, sector)
    if turned is best[1]:
        return turned
    pose, local = patch_in_model(x, t_asm_ref, turned, f_p)
    c = axis_icp(local, m_pts, m_nrm, tree, np.eye(4), voxel, 30, a_m, REFINE_TURN_WEIGHT)
    return np.linalg.inv(t_asm_ref) @ (pose @ np.linalg.inv(c)) @ f_p


def scan_turn(
    m_pts: np.ndarray, m_nrm: np.ndarray, tree: KDTree, x: np.ndarray, t_asm_ref: np.ndarray,
    f_p: np.ndarray, state: np.ndarray, symmetry: Symmetry, voxel: float, sector: float,
) -> np.ndarray:
    """`state` turned about its axis to the turn the turn-sensitive part of the patch fits best.

    Each patch point's truncated point-to-plane residual is weighted by how much a turn moves
    it along its model normal, |n . (axis x lever)|: the points of a round shank or a flat head
    top (weight 0) say nothing about the turn and only add noise, a slot's or a flat's walls
    (weight ~ the radius) fix it. The cost is scanned over one sector in TURN_SCAN_STEP_DEG
    steps; a parabola fitted over +-TURN_FIT_HALF_DEG about the (5-step smoothed) minimum gives
    the turn: the minimum of the raw scan moves with the noise by a few degrees, the basin's
    centre much less. Where the basin is shallow (the parabola rises by less than
    TURN_FIT_RISE of its lowest cost over the half-width) or noisy (by less than TURN_FIT_SNR
    times the costs' scatter about it), the data do not resolve the turn and `state` itself
    (the same object) is returned.
    """
    a_m = f_p[:3, :3] @ unit(symmetry.axis)
    c_m = f_p[:3, :3] @ np.asarray(symmetry.point, dtype=np.float64) + f_p[:3, 3]
    _, local = patch_in_model(x, t_asm_ref, state, f_p)
    n = max(8, int(round(sector / math.radians(TURN_SCAN_STEP_DEG))))
    step = sector / n
    turns = (np.arange(n) - n // 2) * step  # turns[n // 2] == 0: the state as given
    costs = _turn_costs(m_pts, m_nrm, tree, local, a_m, c_m, turns, voxel)
    if not np.isfinite(costs).all():
        return state
    # the sector is periodic: smooth and fit across its ends
    smooth = np.convolve(np.r_[costs[-2:], costs, costs[:2]], np.ones(5) / 5.0, mode="valid")
    k = int(np.argmin(smooth))
    half = max(2, min(int(round(math.radians(TURN_FIT_HALF_DEG) / step)), n // 4))
    offs = np.arange(-half, half + 1)
    x_fit, y_fit = offs * step, costs[(k + offs) % n]
    c0, c1, c2 = np.polynomial.polynomial.polyfit(x_fit, y_fit, 2)
    rise = c2 * (half * step) ** 2
    scatter = float(np.std(y_fit - (c0 + c1 * x_fit + c2 * x_fit**2)))
    if not (c2 > 0.0 and c0 > 0.0) or rise < TURN_FIT_RISE * c0 or rise < TURN_FIT_SNR * scatter:
        return state
    turn = float(turns[k] + np.clip(-c1 / (2.0 * c2), -half * step, half * step))
    return state @ axis_motion(symmetry, turn)


def _turn_costs(
    m_pts: np.ndarray, m_nrm: np.ndarray, tree: KDTree, local: np.ndarray, a_m: np.ndarray,
    c_m: np.ndarray, turns: np.ndarray, voxel: float,
) -> np.ndarray:
    """`scan_turn`'s cost of each turn (rad) of the part about its axis (`a_m` through `c_m`,
    model coordinates): the turn-weighted truncated point-to-plane residuals of the patch
    (`local`, model coordinates) on the model plus those of the model's points near the patch
    on the patch, both ways as `_two_sided_cost`. One way only, the turn follows whichever
    wall of a slot the patch samples more densely (the part scanned alone lying down, then
    standing in the assembly, sees its slot's walls differently): 2-3.5 deg off on a 3 mm slot.
    Unmatched points count as fully truncated, at the mean weight."""
    ptree = cKDTree(local)
    dm, _ = ptree.query(m_pts, k=1, distance_upper_bound=3.0 * voxel)
    near = np.isfinite(dm)  # the model points the patch could show
    mp, mn = m_pts[near], m_nrm[near]
    w_m = np.abs(np.einsum("ij,ij->i", mn, np.cross(a_m, mp - c_m)))

    def truncated(res: np.ndarray, w: np.ndarray, ok: np.ndarray, w_all: np.ndarray) -> float:
        miss = float(ok.size - ok.sum()) * float(w_all.mean()) if w_all.size else 0.0
        total = float(w.sum()) + miss
        return float((w @ np.minimum(res**2, voxel**2) + miss * voxel**2) / total) if total > 0 else math.inf

    out = np.empty(len(turns))
    for k, turn in enumerate(turns):
        # the patch turned by -turn about the model's axis = the part turned by +turn
        r = axis_angle(a_m, -float(turn))
        moved = (local - c_m) @ r.T + c_m
        d, j = tree.query(moved, k=1, distance_upper_bound=3.0 * voxel)
        ok = np.isfinite(d)
        q, nq = m_pts[j[ok]], m_nrm[j[ok]]
        w = np.abs(np.einsum("ij,ij->i", nq, np.cross(a_m, q - c_m)))
        if w.sum() <= 0.0:
            return np.full(len(turns), math.inf)
        cost = truncated(np.einsum("ij,ij->i", moved[ok] - q, nq), w, ok, w)
        # the model's points turned by +turn onto the patch as it is
        back = (mp - c_m) @ r + c_m
        nb = mn @ r
        d, j = ptree.query(back, k=1, distance_upper_bound=3.0 * voxel)
        ok = np.isfinite(d)
        cost += truncated(np.einsum("ij,ij->i", back[ok] - local[j[ok]], nb[ok]), w_m[ok], ok, w_m)
        out[k] = cost
    return out


def _two_sided_cost(
    patch: np.ndarray, m_pts: np.ndarray, m_nrm: np.ndarray, tree: KDTree, voxel: float
) -> float:
    """Lower is better: minus the geometric mean of the patch share explained by the model and
    the share of the model (near the patch) explained by the patch, within one voxel.

    Both ways: a turned screw's slot leaves patch points unexplained *and* model points (the
    head top over the slot the patch shows) without a patch point.
    """
    d, _ = tree.query(patch, k=1, distance_upper_bound=voxel)
    cov = float(np.isfinite(d).mean())
    # Model points near the patch (within 3 voxels) are the ones it could show.
    dp, _ = cKDTree(patch).query(m_pts, k=1, distance_upper_bound=3.0 * voxel)
    near = np.isfinite(dp)
    fit = float((dp[near] <= voxel).mean()) if near.any() else 0.0
    return -math.sqrt(cov * fit)


def axis_icp(
    src: np.ndarray, tgt: np.ndarray, normals: np.ndarray, tree: KDTree, init: np.ndarray,
    max_dist: float, iters: int, axis: np.ndarray | None, turn_weight: float = 0.0,
) -> np.ndarray:
    """Point-to-plane ICP of `src` onto `tgt`; with `axis`, rotation only about that direction."""
    if axis is None:
        return icp_point_to_plane(src, tgt, normals, tree, init, max_dist, iters)
    t = np.array(init, dtype=np.float64)
    turned = 0.0
    for _ in range(iters):
        moved = src @ t[:3, :3].T + t[:3, 3]
        d, j = tree.query(moved, k=1, distance_upper_bound=max_dist)
        m = np.isfinite(d)
        if m.sum() < 6:
            break
        p, q, n = moved[m], tgt[j[m]], normals[j[m]]
        c = p.mean(axis=0)
        # Rotation w * axis about the centroid plus a translation: 4 unknowns.
        a = np.hstack([(np.cross(p - c, n) @ axis)[:, None], n])
        b = np.einsum("ij,ij->i", q - p, n)
        h = a.T @ a
        g = a.T @ b
        h += 1e-6 * (np.trace(h) / 4.0 + 1e-12) * np.eye(4)
        # A weak pull back to the start's turn: a round head (whose turn only a small slot
        # fixes) would otherwise drift with the noise; a square or hexagonal one overrides it.
        lam = turn_weight * float(m.sum()) * max_dist**2
        h[0, 0] += lam
        g[0] -= lam * turned
        sol = np.linalg.solve(h, g)
        turned += float(sol[0])
        r = axis_angle(axis, float(sol[0]))
        step = np.eye(4)
        step[:3, :3] = r
        step[:3, 3] = c - r @ c + sol[1:]
        t = step @ t
        if abs(sol[0]) < 5e-5 and np.linalg.norm(sol[1:]) < 5e-6:
            break
    return t


def _turn_about(r: np.ndarray, axis: np.ndarray) -> float:
    """Signed angle (rad) of rotation `r` about unit `axis` (its component along the axis)."""
    v = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]])
    return math.atan2(float(v @ axis), float(np.trace(r)) - 1.0)


def axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def unit(v: tuple[float, float, float]) -> np.ndarray:
    """`v` as a unit (3,) array."""
    a = np.asarray(v, dtype=np.float64)
    return a / max(float(np.linalg.norm(a)), 1e-12)
