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
from perception.axis_refine import (
    REFINE_STARTS,
    axis_angle,
    axis_motion,
    patch_in_model,
    refine_about_axis,
    unit,
)
from perception.icp import icp_point_to_plane, subsample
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
#: Slide error (m) allowed between a threaded part's states: a turn further than this much slide
#: implies from the thread's is ruled out (1 mm: 28 deg at a 12.75 mm pitch).
HELIX_SLIDE_TOL = 0.001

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
    and has its turn about it refined the same way (multi-start ICP, then `scan_turn` where ICP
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
    scored = _candidate_states(refs, reg_p, f_r, f_p, prev, symmetry)
    states = [st for _, st in scored]
    best = min(scored, key=lambda x: x[0])[1]
    if symmetry is not None and not symmetry.is_none:
        # The part model at the part's resolution and its visible patch, shared by the
        # searches and refinements.
        model_p = prepare(clean_pcd(part_model, "part model"), v_p)
        pts = residual if len(residual) >= 10 else points_colours(assembled_model)[0]
        fit = _Fit(model_p, pts, f_p, symmetry, v_p)
        if previous is not None:
            best, reg_p = _with_previous(fit, scored, states, reg_r, reg_p, refs, f_r, prev, thread_pitch)
        elif REFINE_STARTS > 0:
            # No previous state: the registered axis is kept, the turn about it refined the same way.
            a_reg = best[:3, :3] @ unit(symmetry.axis)
            best = refine_about_axis(model_p, pts, reg_r.transform @ f_r, f_p, best, symmetry, v_p, a_reg)
    rms = math.sqrt((reg_r.inlier_rmse**2 + reg_p.inlier_rmse**2) / 2.0)
    return StateEstimate(
        matrix=best,
        rms_m=rms,
        fitness=min(reg_r.fitness, reg_p.fitness),
        part_registration=reg_p,
        reference_registration=reg_r,
        alternatives=tuple(states),
    )


@dataclass(frozen=True)
class _Fit:
    """What the searches and refinements of a symmetric part's state share: its model
    prepared at its resolution, its visible patch (N,3+, assembled frame), its frame in its
    model, its symmetry, the resolution (m)."""

    model: Prepared
    patch: np.ndarray
    f_p: np.ndarray
    symmetry: Symmetry
    voxel: float


def _candidate_states(
    refs: list[tuple[np.ndarray, float]], reg_p: Registration, f_r: np.ndarray, f_p: np.ndarray,
    prev: np.ndarray, symmetry: Symmetry | None,
) -> list[tuple[float, np.ndarray]]:
    """Every state the registrations allow, with its distance to the previous state (plus the
    reference's penalty): each reference pose x each part pose x each symmetry-equivalent turn."""
    # A symmetric part's registration may land on any equivalent pose: consider them all.
    options = [reg_p.transform]
    sym = [np.eye(4)]
    if symmetry is not None:
        options += [t for t, fit in reg_p.candidates if fit >= 0.9 * reg_p.fitness]
        sym = symmetry.rotations()
    # g acts in the part's own frame: the part looks the same after t_p @ f_p @ g.
    return [
        (pose_distance(st, prev) + pen, st)
        for t_r, pen in refs
        for st in (np.linalg.inv(t_r @ f_r) @ t_p @ f_p @ g for t_p in options for g in sym)
    ]


def _with_previous(
    fit: _Fit, scored: list[tuple[float, np.ndarray]], states: list[np.ndarray], reg_r: Registration,
    reg_p: Registration, refs: list[tuple[np.ndarray, float]], f_r: np.ndarray, prev: np.ndarray,
    thread_pitch: float | None,
) -> tuple[np.ndarray, Registration]:
    """A symmetric part's state after an action from `prev` (the action keeps the part's axis),
    and the part registration it comes from; `states` gets the screw-motion solution."""
    symmetry, f_p = fit.symmetry, fit.f_p
    a = unit(symmetry.axis)
    a_prev = prev[:3, :3] @ a
    # The paper's "solution that reflects the actual rotation": the axis does not flip.
    kept = [(d, st) for d, st in scored if float(a_prev @ (st[:3, :3] @ a)) > 0.0]
    # The action's own motion from S_{i-1} (turn about and slide along the axis): used
    # when every registration flips the part, or when it explains the part's visible
    # patch clearly better than the registration does (a small patch misleads FPFH).
    t_ra = reg_r.transform @ f_r
    st, reg_s = _screw_search(fit.model, fit.patch, t_ra, f_p, prev, symmetry, fit.voxel, reg_p)
    states.append(st)
    if kept:
        scored = kept
        reg_best = min(kept, key=lambda x: x[0])[1]
        pose = t_ra @ reg_best @ np.linalg.inv(f_p)
        if reg_s.coverage > _patch_coverage(fit.model, fit.patch, pose, fit.voxel) + SCREW_MARGIN:
            scored, reg_p = [(0.0, st)], reg_s
    else:
        scored, reg_p = [(0.0, st)], reg_s
    best = min(scored, key=lambda x: x[0])[1]
    if REFINE_STARTS <= 0:
        return best, reg_p
    # Which reference registration the chosen state came from (alternatives are rare).
    t_ref = min((t_r @ f_r for t_r, _ in refs), key=lambda t: float(np.abs(t - t_ra).sum()))
    span = None
    if thread_pitch is not None:
        # The thread bounds the turn loosely (slide errors of both states add up), the slot
        # fixes it finer where it shows: the helix replaces only a turn it rules out.
        helix = _helix_turn(best, prev, symmetry, thread_pitch)
        window = 2.0 * math.pi * HELIX_SLIDE_TOL / thread_pitch
        if math.radians(AssemblyState(best).error_to(helix, symmetry)[1]) > window:
            best, span = helix, 2.0 * window
    best = refine_about_axis(fit.model, fit.patch, t_ref, f_p, best, symmetry, fit.voxel, a_prev, span)
    return best, reg_p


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
    a = unit(symmetry.axis)
    # The slide is bounded by the part's own length along its axis.
    along = (m_pts - f_p[:3, 3]) @ f_p[:3, :3] @ a
    length = float(along.max() - along.min())
    slides = np.arange(-length, length + 1e-9, SCREW_STEP_VOXELS * voxel)
    turns = [2.0 * math.pi * k / (SCREW_TURNS * max(1, symmetry.order)) for k in range(SCREW_TURNS)]

    best: tuple[float, float, np.ndarray] | None = None
    for turn in turns:
        for slide in slides:
            st = prev @ axis_motion(symmetry, turn, float(slide))
            d, _ = tree.query(patch_in_model(x, t_asm_ref, st, f_p)[1], k=1, distance_upper_bound=voxel)
            score = float(np.isfinite(d).mean())
            # Ties go to the smaller motion (the prior: the part moved as little as it must).
            key = (score, -abs(float(slide)) - abs(turn) * voxel)
            if best is None or key > best[:2]:
                best = (key[0], key[1], st)
    assert best is not None  # slides and turns are never empty
    # ICP of the patch onto the model (the patch is a subset of the model's surface).
    pose, local = patch_in_model(x, t_asm_ref, best[2], f_p)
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
    a, p = unit(symmetry.axis), np.asarray(symmetry.point, dtype=np.float64)
    axis = prev[:3, :3] @ a
    at = state[:3, :3] @ p + state[:3, 3]  # the axis point: where the part is now
    slide = float((at - (prev[:3, :3] @ p + prev[:3, 3])) @ axis)
    out = np.eye(4)
    out[:3, :3] = axis_angle(axis, -2.0 * math.pi * slide / pitch) @ prev[:3, :3]
    out[:3, 3] = at - out[:3, :3] @ p
    return out


