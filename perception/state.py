"""Assembly state estimation (paper 3.4, Eq. 14-16).

Each part model and the reference model are registered, with no initial guess, onto the model
of the assembled part (FPFH + sample consensus + ICP, `perception.registration`). The state is
the pose of the non-reference part in the reference part's frame. For a part with rotational
symmetry the registration cannot tell the symmetry-equivalent poses apart; the one nearest the
previous state is kept (the paper keeps "the one that reflects the actual rotation").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.spatial import cKDTree

from domains.catalogue import Symmetry
from domains.errors import CloudError, InputError
from domains.se3 import matrix_to_euler, rotation_angle
from domains.state import AssemblyState
from perception.icp import icp_point_to_plane, subsample
from perception.kdtree import KDTree
from perception.registration import (
    Prepared,
    Registration,
    choose_voxel,
    clean_pcd,
    points_colours,
    prepare,
    register,
)


@dataclass(frozen=True)
class StateEstimate:
    """The estimated assembly state with the registrations it came from."""

    #: (4, 4) pose of the part in the reference part's frame (m): T_reference_part (Eq. 16).
    matrix: np.ndarray
    #: RMS (m) of the inlier distances of both registrations (Table 5's figure).
    rms_m: float
    #: The lower of the two registrations' fitness, in [0, 1].
    fitness: float
    part_registration: Registration
    reference_registration: Registration
    #: Every symmetry-equivalent state considered (4x4 each); `matrix` is one of them.
    alternatives: tuple[np.ndarray, ...] = field(default=())

    @property
    def translation_mm(self) -> tuple[float, float, float]:
        """D_x, D_y, D_z of Eq. 14 in millimetres."""
        t = self.matrix[:3, 3] * 1000.0
        return (float(t[0]), float(t[1]), float(t[2]))

    @property
    def euler_deg(self) -> tuple[float, float, float]:
        """(psi, theta, phi) of Eq. 15 in degrees."""
        return euler_deg(self.matrix)

    @property
    def state(self) -> AssemblyState:
        """The state as `domains.state.AssemblyState` (the skill-script type)."""
        return AssemblyState(self.matrix)


#: Pose-distance handicap (rad-equivalent) of a reference registration other than the best.
REFERENCE_PENALTY = 0.3
#: Grid of the screw-motion search from the previous state: turns per symmetry sector, and
#: the axial step in voxels.
SCREW_TURNS = 12
SCREW_STEP_VOXELS = 0.5
#: Share of the visible patch the screw-motion solution must explain beyond the registration's.
SCREW_MARGIN = 0.05
#: Starts over one symmetry sector of the final refinement about a symmetric part's axis.
REFINE_STARTS = 12
#: Two-sided score gain (of 1) another start needs over the first to be taken.
REFINE_MARGIN = 0.02
#: Weight (per matched point, in units of the ICP distance squared) of the pull to the start's turn.
REFINE_TURN_WEIGHT = 1.0
#: Slide error (m) allowed between a threaded part's states: a turn further than this much slide
#: implies from the thread's is ruled out (1 mm: 28 deg at a 12.75 mm pitch).
HELIX_SLIDE_TOL = 0.001
#: Turn scan after the refinement (see `_scan_turn`): scan step (deg), half-width (deg) of the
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


def euler_deg(t: np.ndarray) -> tuple[float, float, float]:
    """Euler angles (psi about X, theta about Y, phi about Z) of Eq. 15, in degrees
    (`domains.se3.matrix_to_euler`, gimbal lock included)."""
    psi, theta, phi = matrix_to_euler(t)
    return (math.degrees(psi), math.degrees(theta), math.degrees(phi))


def pose_distance(a: np.ndarray, b: np.ndarray, length: float = 0.05) -> float:
    """Rotation angle (rad) plus translation offset over `length` (m): a scale-free pose gap."""
    return rotation_angle(a[:3, :3].T @ b[:3, :3]) + float(np.linalg.norm(a[:3, 3] - b[:3, 3])) / length


def estimate_state(
    part_model: object,
    reference_model: object,
    assembled_model: object,
    *,
    previous: np.ndarray | None = None,
    symmetry: Symmetry | None = None,
    part_frame: np.ndarray | None = None,
    reference_frame: np.ndarray | None = None,
    voxel: float | None = None,
    seed: int = 0,
    thread_pitch: float | None = None,
) -> StateEstimate:
    """Estimate the pose of a part in its reference part's frame after an action.

    part_model, reference_model: clouds of each part alone; assembled_model: cloud of the
    assembled part. part_frame / reference_frame: (4,4) pose of each part's own frame in its
    model's coordinates (identity when the models are in the parts' frames). previous: (4,4)
    state before the action (S_{i-1}; identity when None), used to pick among the
    symmetry-equivalent solutions. symmetry: the part's rotational symmetry (in the part's own
    frame). With both `previous` and `symmetry`, the action is taken to keep the part's axis
    (a demonstrated action turns and slides a part, it does not flip it): solutions whose axis
    turned by more than 90 degrees from the previous state's are dropped, and when none is left
    the state is searched for by a screw motion (turn about, slide along the axis) from the
    previous state, refined by ICP. thread_pitch: advance (m) per full turn of a part the action
    drives along its thread (screwing a screw); with `previous` and `symmetry`, a turn that its
    slide along the axis rules out (further than HELIX_SLIDE_TOL of slide from the thread's; a
    turn about +axis drives the part towards -axis, as in the executor) is replaced by the
    slide's before the refinement. A symmetric part without `previous` keeps its registered axis
    and has its turn about it refined the same way (multi-start ICP, then `_scan_turn` where ICP
    cannot tell the turn).
    """
    f_p = np.eye(4) if part_frame is None else np.asarray(part_frame, dtype=np.float64)
    f_r = np.eye(4) if reference_frame is None else np.asarray(reference_frame, dtype=np.float64)
    prev = np.eye(4) if previous is None else np.asarray(previous, dtype=np.float64)
    if thread_pitch is not None and not (thread_pitch > 0 and math.isfinite(thread_pitch)):
        raise InputError(f"thread_pitch must be a positive length in metres; got {thread_pitch}")
    for name, m in (("part_frame", f_p), ("reference_frame", f_r), ("previous", prev)):
        if m.shape != (4, 4) or not np.isfinite(m).all():
            raise InputError(f"{name} must be a finite 4x4 pose; got shape {m.shape}")
    reg_r = register(reference_model, assembled_model, voxel=voxel, seed=seed)
    # The part is searched for among the assembled points the reference does not explain:
    # a small part is otherwise easily matched onto the large reference's surface.
    residual = _unexplained(assembled_model, reference_model, reg_r)
    # The part's own size sets its resolution (the residual may be a small visible patch).
    v_p = voxel if voxel is not None else _part_voxel(part_model)
    try:
        # The residual is the part's visible patch: it should be explained as a whole too.
        reg_p = register(part_model, residual, voxel=v_p, seed=seed, rank="both")
    except CloudError:  # the reference explains (almost) everything: search the whole model
        reg_p = register(part_model, assembled_model, voxel=v_p, seed=seed)
    # A nearly symmetric reference (the board turned by 180 degrees differs only by small
    # holes) may register either way: alternatives as good are kept, at a small penalty, and
    # the previous state decides (the paper's "solution consistent with the action").
    refs = [(reg_r.transform, 0.0)] + [
        (t, REFERENCE_PENALTY) for t, fit in reg_r.candidates if fit >= reg_r.fitness - 0.01
    ]
    # A symmetric part's registration may land on any equivalent pose: consider them all.
    options = [reg_p.transform]
    sym = [np.eye(4)]
    if symmetry is not None:
        options += [t for t, fit in reg_p.candidates if fit >= 0.9 * reg_p.fitness]
        sym = symmetry.rotations()
    # g acts in the part's own frame: the part looks the same after t_p @ f_p @ g.
    scored = [
        (pose_distance(st, prev) + pen, st)
        for t_r, pen in refs
        for st in (np.linalg.inv(t_r @ f_r) @ t_p @ f_p @ g for t_p in options for g in sym)
    ]
    states = [st for _, st in scored]
    symmetric = symmetry is not None and not symmetry.is_none
    axis_prior = previous is not None and symmetric
    if symmetric:
        # The part model at the part's resolution and its visible patch, shared by the
        # searches and refinements below.
        model_p = prepare(clean_pcd(part_model, "part model"), v_p)
        pts = residual if len(residual) >= 10 else points_colours(assembled_model)[0]
    if axis_prior:
        assert symmetry is not None
        a = _unit(symmetry.axis)
        a_prev = prev[:3, :3] @ a
        # The paper's "solution that reflects the actual rotation": the axis does not flip.
        kept = [(d, st) for d, st in scored if float(a_prev @ (st[:3, :3] @ a)) > 0.0]
        # The action's own motion from S_{i-1} (turn about and slide along the axis): used
        # when every registration flips the part, or when it explains the part's visible
        # patch clearly better than the registration does (a small patch misleads FPFH).
        t_ra = reg_r.transform @ f_r
        st, reg_s = _screw_search(model_p, pts, t_ra, f_p, prev, symmetry, v_p, reg_p)
        states.append(st)
        if kept:
            scored = kept
            reg_best = min(kept, key=lambda x: x[0])[1]
            pose = t_ra @ reg_best @ np.linalg.inv(f_p)
            if reg_s.coverage > _patch_coverage(model_p, pts, pose, v_p) + SCREW_MARGIN:
                scored, reg_p = [(0.0, st)], reg_s
        else:
            scored, reg_p = [(0.0, st)], reg_s
    best = min(scored, key=lambda x: x[0])[1]
    if axis_prior and REFINE_STARTS > 0:
        assert symmetry is not None
        # Which reference registration the chosen state came from (alternatives are rare).
        t_ref = min((t_r @ f_r for t_r, _ in refs),
                    key=lambda t: float(np.abs(t - t_ra).sum()))
        span = None
        if thread_pitch is not None:
            # The thread bounds the turn loosely (slide errors of both states add up), the slot
            # fixes it finer where it shows: the helix replaces only a turn it rules out.
            helix = _helix_turn(best, prev, symmetry, thread_pitch)
            window = 2.0 * math.pi * HELIX_SLIDE_TOL / thread_pitch
            if math.radians(AssemblyState(best).error_to(helix, symmetry)[1]) > window:
                best, span = helix, 2.0 * window
        best = _refine_about_axis(model_p, pts, t_ref, f_p, best, symmetry, v_p, a_prev, span)
    elif symmetric and REFINE_STARTS > 0:
        assert symmetry is not None
        # No previous state: the registered axis is kept, the turn about it refined the same way.
        a_reg = best[:3, :3] @ _unit(symmetry.axis)
        best = _refine_about_axis(model_p, pts, reg_r.transform @ f_r, f_p, best, symmetry, v_p, a_reg)
    rms = math.sqrt((reg_r.inlier_rmse**2 + reg_p.inlier_rmse**2) / 2.0)
    return StateEstimate(
        matrix=best,
        rms_m=rms,
        fitness=min(reg_r.fitness, reg_p.fitness),
        part_registration=reg_p,
        reference_registration=reg_r,
        alternatives=tuple(states),
    )


def _part_voxel(part: object) -> float:
    pts, _ = points_colours(part)
    if len(pts) < 2:
        raise CloudError(f"part model has {len(pts)} finite points; at least 10 are needed")
    return choose_voxel(pts, pts)


def _unexplained(assembled: object, reference: object, reg: Registration) -> np.ndarray:
    """Points (N,3|6) of `assembled` the registered reference does not explain (> 3 rmse away)."""
    a_pts, a_rgb = points_colours(assembled)
    r_pts, _ = points_colours(reference)
    moved = r_pts @ reg.transform[:3, :3].T + reg.transform[:3, 3]
    d, _ = cKDTree(moved).query(a_pts, k=1)
    # 3x the registration's own residual: beyond the sensor noise, yet below a small part's size.
    keep = d > max(3.0 * reg.inlier_rmse, 0.25 * reg.voxel)
    out = a_pts[keep]
    return out if a_rgb is None else np.hstack([out, a_rgb[keep]])


def _unit(v: tuple[float, float, float]) -> np.ndarray:
    a = np.asarray(v, dtype=np.float64)
    return a / max(float(np.linalg.norm(a)), 1e-12)


def _patch_coverage(model: Prepared, patch: np.ndarray, pose: np.ndarray, voxel: float) -> float:
    """Share of `patch` (N,3+) within one voxel of the part model moved by `pose` (4,4)."""
    x = subsample(np.asarray(patch, dtype=np.float64)[:, :3], PATCH_POINTS)
    inv = np.linalg.inv(pose)
    d, _ = model.down_tree.query(x @ inv[:3, :3].T + inv[:3, 3], k=1, distance_upper_bound=voxel)
    return float(np.isfinite(d).mean())


#: Patch points that score a pose (evenly strided: deterministic).
PATCH_POINTS = 1500


def _screw_search(
    model: Prepared,
    patch: np.ndarray,
    t_asm_ref: np.ndarray,
    f_p: np.ndarray,
    prev: np.ndarray,
    symmetry: Symmetry,
    voxel: float,
    reg_p: Registration,
) -> tuple[np.ndarray, Registration]:
    """The state prev @ (turn about, slide along the symmetry axis) that best explains `patch`.

    patch: (N,3+) assembled points attributed to the part; t_asm_ref: (4,4) reference part's
    frame in the assembled model. Returns the ICP-refined state and a Registration of the part
    model onto the assembled model at that state. Scored by the share of the patch within one
    voxel of the part model (the patch is what the part shows; the rest may be hidden).
    model: the part model prepared at `voxel`.
    """
    m_pts, m_nrm, tree = np.asarray(model.down.points), np.asarray(model.down.normals), model.down_tree
    x = subsample(np.asarray(patch, dtype=np.float64)[:, :3], PATCH_POINTS)
    a = _unit(symmetry.axis)
    # The slide is bounded by the part's own length along its axis.
    along = (m_pts - f_p[:3, 3]) @ f_p[:3, :3] @ a
    length = float(along.max() - along.min())
    slides = np.arange(-length, length + 1e-9, SCREW_STEP_VOXELS * voxel)
    turns = [2.0 * math.pi * k / (SCREW_TURNS * max(1, symmetry.order)) for k in range(SCREW_TURNS)]

    best: tuple[float, float, np.ndarray] | None = None
    for turn in turns:
        for slide in slides:
            st = prev @ _axis_motion(symmetry, turn, float(slide))
            d, _ = tree.query(_patch_in_model(x, t_asm_ref, st, f_p)[1], k=1, distance_upper_bound=voxel)
            score = float(np.isfinite(d).mean())
            # Ties go to the smaller motion (the prior: the part moved as little as it must).
            key = (score, -abs(float(slide)) - abs(turn) * voxel)
            if best is None or key > best[:2]:
                best = (key[0], key[1], st)
    assert best is not None  # slides and turns are never empty
    # ICP of the patch onto the model (the patch is a subset of the model's surface).
    pose, local = _patch_in_model(x, t_asm_ref, best[2], f_p)
    c = np.eye(4)
    for dist in (2.0 * voxel, voxel):
        c = icp_point_to_plane(local, m_pts, m_nrm, tree, c, dist, 30)
    refined = pose @ np.linalg.inv(c)
    state = np.linalg.inv(t_asm_ref) @ refined @ f_p
    # ICP on a small patch may tilt the part: keep it only if the axis stays put.
    if float((prev[:3, :3] @ a) @ (state[:3, :3] @ a)) < math.cos(math.radians(10.0)):
        state, refined = best[2], pose
    inv = np.linalg.inv(refined)
    d, _ = tree.query(x @ inv[:3, :3].T + inv[:3, 3], k=1, distance_upper_bound=voxel)
    inl = np.isfinite(d)
    rmse = float(np.sqrt(np.mean(d[inl] ** 2))) if inl.any() else float("inf")
    moved = m_pts @ refined[:3, :3].T + refined[:3, 3]
    dp, _ = cKDTree(x).query(moved, k=1, distance_upper_bound=voxel)
    reg = replace(
        reg_p, transform=refined, fitness=float(np.isfinite(dp).mean()), inlier_rmse=rmse,
        voxel=voxel, candidates=(), coverage=float(inl.mean()),
    )
    return state, reg


def _helix_turn(state: np.ndarray, prev: np.ndarray, symmetry: Symmetry, pitch: float) -> np.ndarray:
    """`state` with its turn about the axis replaced by the one its slide from `prev` implies.

    A part driven along its thread turns by -2 pi slide / pitch about its axis (the executor's
    convention). That fixes the turn only to 360 deg x slide error / pitch (14 deg per 0.5 mm at
    a 12.75 mm pitch): enough to rule out a slot found a quarter turn off, not to replace it.
    """
    a, p = _unit(symmetry.axis), np.asarray(symmetry.point, dtype=np.float64)
    axis = prev[:3, :3] @ a
    at = state[:3, :3] @ p + state[:3, 3]  # the axis point: where the part is now
    slide = float((at - (prev[:3, :3] @ p + prev[:3, 3])) @ axis)
    out = np.eye(4)
    out[:3, :3] = _axis_angle(axis, -2.0 * math.pi * slide / pitch) @ prev[:3, :3]
    out[:3, 3] = at - out[:3, :3] @ p
    return out


def _align_axis(state: np.ndarray, symmetry: Symmetry, axis: np.ndarray) -> np.ndarray:
    """`state` turned (about the part's own axis point) so that its symmetry axis is `axis`."""
    a = _unit(symmetry.axis)
    cur = state[:3, :3] @ a
    w = np.cross(cur, axis)
    s, c = float(np.linalg.norm(w)), float(cur @ axis)
    if s < 1e-12:
        return state
    r = _axis_angle(w / s, math.atan2(s, c))
    p = state[:3, :3] @ np.asarray(symmetry.point, dtype=np.float64) + state[:3, 3]
    m = np.eye(4)
    m[:3, :3] = r
    m[:3, 3] = p - r @ p
    return m @ state


def _refine_about_axis(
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
    a_m = f_p[:3, :3] @ _unit(symmetry.axis)
    sector = 2.0 * math.pi / max(1, symmetry.order)
    if span is not None:
        sector = min(span, sector)
    best: tuple[float, np.ndarray] | None = None
    pulled: list[float] = []  # how far ICP turned each start (rad)
    for k in range(REFINE_STARTS):
        turn = sector * (k / REFINE_STARTS - 0.5) if k else 0.0
        pose, local = _patch_in_model(x, t_asm_ref, state @ _axis_motion(symmetry, turn), f_p)
        c = np.eye(4)
        for dist in (2.0 * voxel, voxel):
            c = _icp(local, m_pts, m_nrm, tree, c, dist, 30, a_m if keep_axis is not None else None,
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
    turned = _scan_turn(m_pts, m_nrm, tree, x, t_asm_ref, f_p, best[1], symmetry, voxel, sector)
    if turned is best[1]:
        return turned
    pose, local = _patch_in_model(x, t_asm_ref, turned, f_p)
    c = _icp(local, m_pts, m_nrm, tree, np.eye(4), voxel, 30, a_m, REFINE_TURN_WEIGHT)
    return np.linalg.inv(t_asm_ref) @ (pose @ np.linalg.inv(c)) @ f_p


def _scan_turn(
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
    a_m = f_p[:3, :3] @ _unit(symmetry.axis)
    c_m = f_p[:3, :3] @ np.asarray(symmetry.point, dtype=np.float64) + f_p[:3, 3]
    _, local = _patch_in_model(x, t_asm_ref, state, f_p)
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
    return state @ _axis_motion(symmetry, turn)


def _turn_costs(
    m_pts: np.ndarray, m_nrm: np.ndarray, tree: KDTree, local: np.ndarray, a_m: np.ndarray,
    c_m: np.ndarray, turns: np.ndarray, voxel: float,
) -> np.ndarray:
    """`_scan_turn`'s cost of each turn (rad) of the part about its axis (`a_m` through `c_m`,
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
        r = _axis_angle(a_m, -float(turn))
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


def _axis_motion(symmetry: Symmetry, turn: float, slide: float = 0.0) -> np.ndarray:
    """(4,4) turn (rad) about and slide (m) along the symmetry axis, in the part's own frame."""
    a, p = _unit(symmetry.axis), np.asarray(symmetry.point, dtype=np.float64)
    m = np.eye(4)
    m[:3, :3] = _axis_angle(a, turn)
    m[:3, 3] = p - m[:3, :3] @ p + slide * a
    return m


def _patch_in_model(
    x: np.ndarray, t_asm_ref: np.ndarray, state: np.ndarray, f_p: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(pose of the part model in assembled coordinates at `state`, patch `x` in model coordinates)."""
    pose = t_asm_ref @ state @ np.linalg.inv(f_p)
    inv = np.linalg.inv(pose)
    return pose, x @ inv[:3, :3].T + inv[:3, 3]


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


def _icp(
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
        r = _axis_angle(axis, float(sol[0]))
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


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)
