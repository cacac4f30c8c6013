"""Simulated demonstration folders (``perception.demofolder``), written as ``pad demonstrate`` does.

From a scenario's ground-truth skill script: every part and tool is shown on the turntable
first (object views, extracted as the PAD rig does), the simulated human performs the actions
(skeleton stream), and after each action the assembled part is scanned over a full turn and
fused (``states/step_<i>.ply``, i = 1..n). ``truth.json`` holds what really happened.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import Executor, Future, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from domains.catalogue import Catalogue, ObjectSpec, load_catalogue
from domains.errors import InputError
from domains.skills import SkillScript, read_skill_script
from perception.demofolder import (
    DemoMeta,
    DemoTruth,
    SkeletonInfo,
    StateModel,
    TruthSegment,
    TruthStep,
    View,
    building,
    write_meta,
    write_skeleton_stream,
    write_state,
    write_truth,
    write_view,
)
from perception.meshes import object_mesh, resting_pose
from perception.modelling import fuse_views
from perception.sim.camera import Body, RGBDCamera
from perception.sim.turntable import Turntable, object_views

SCENARIO_DIR = Path(__file__).resolve().parents[2] / "domains" / "assembly" / "scenarios"


def scenarios() -> list[str]:
    """Names of the scenarios shipped in ``domains/assembly/scenarios``."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.json"))


def scenario_script(name_or_path: str | os.PathLike[str]) -> SkillScript:
    """The ground-truth skill script of a shipped scenario name or a JSON file path."""
    p = Path(name_or_path)
    if p.suffix.lower() == ".json" or p.is_file():
        return read_skill_script(p)
    path = SCENARIO_DIR / f"{name_or_path}.json"
    if not path.is_file():
        raise InputError(f"unknown scenario '{name_or_path}'; known: {', '.join(scenarios()) or 'none'}")
    return read_skill_script(path)


@dataclass(frozen=True)
class DemoOptions:
    """How much to render: views per part (full turn, also the part's model), per state, camera."""

    part_views: int = 8
    state_views: int = 8
    rate_hz: float = 20.0
    camera: RGBDCamera = field(default_factory=RGBDCamera)


@dataclass(frozen=True)
class DemoResult:
    """What was written: the folder, the object ids shown, the number of steps, skeleton samples."""

    path: Path
    objects: tuple[str, ...]
    steps: int
    samples: int


def _views_for(spec: ObjectSpec, opts: DemoOptions) -> int:
    # the catalogue says 2 templates for symmetric, 4 for asymmetric objects; parts get a full
    # turn as well because their views are also fused into the part's 3D model
    return max(spec.templates, opts.part_views) if spec.kind == "part" else spec.templates


def _assembly_poses(script: SkillScript) -> list[tuple[str, dict[str, np.ndarray]]]:
    """Per step: (root part, {member part -> T_root_member}) of the assembled part it creates.

    A composite has the frame of its first part (the root); a single part that already belongs
    to an assembly is looked up in it, so later steps on it move it within that assembly.
    """
    group: dict[str, tuple[str, dict[str, np.ndarray]]] = {}

    def lookup(name: str) -> tuple[str, dict[str, np.ndarray]]:
        return group.get(name, (name, {name: np.eye(4)}))

    out = []
    for s in script.steps:
        base = script.base_of(s.reference)  # a composite reference has its first part's frame
        root, members = lookup(base)  # the assembly that part belongs to now
        T_root_ref = members[base]
        T_root_part = T_root_ref @ s.state.matrix
        new = {k: v.copy() for k, v in members.items()}
        p_root, p_members = lookup(s.part)
        if p_root == root and s.part in members:
            new[s.part] = T_root_part
        else:  # the part (or the composite it belongs to) joins this assembly rigidly
            T_p_inv = np.linalg.inv(p_members.get(s.part, np.eye(4)))
            for name, T in p_members.items():
                new[name] = T_root_part @ T_p_inv @ T
        entry = (root, new)
        for name in (*new, s.result):
            group[name] = entry
        out.append(entry)
    return out


def write_demonstration(
    out: str | os.PathLike[str],
    *,
    scenario: str | os.PathLike[str] = "paper",
    subject: int = 0,
    seed: int = 0,
    catalogue: Catalogue | None = None,
    options: DemoOptions | None = None,
    progress: Callable[[str], None] | None = None,
    pool: Executor | None = None,
) -> DemoResult:
    """Simulate a demonstration of ``scenario`` and write its folder at ``out`` (must not hold files).

    pool: optional worker processes for the scans (each object and each state is one job); the
    folder is the same byte for byte with or without it.
    """
    opts = options or DemoOptions()
    target = Path(out)
    if target.exists() and (not target.is_dir() or any(target.iterdir())):
        raise InputError(f"{target}: exists and is not an empty folder; choose another --out")
    script = scenario_script(scenario)
    cat = catalogue or load_catalogue()
    ids = [*script.parts(), *script.tools()]
    missing = [i for i in ids if i not in cat]
    if missing:
        raise InputError(f"scenario objects not in the catalogue: {', '.join(missing)}; known: {', '.join(cat.ids())}")
    try:
        from perception.sim.human import simulate_session
    except ImportError as err:  # pragma: no cover - the simulated human ships with PAD
        raise InputError(f"the simulated human (perception.sim.human) is not available: {err}") from None
    say = progress or (lambda _msg: None)
    tt = Turntable(camera=opts.camera).scanning()
    object_jobs, poses, state_jobs = _scan_jobs(script, cat, ids, opts, seed)
    with building(target) as tmp:
        run = _Jobs(pool)
        for spec, T_tt_obj, n, start, scan_seed in object_jobs:
            run.add(f"turntable: {spec.id} ({n} views)", _write_object_views, tmp, opts.camera, spec, T_tt_obj, n,
                    start, scan_seed)
        for (i, specs, T_tt_root, members, n_views, scan_seed), step in zip(state_jobs, script.steps, strict=True):
            run.add(f"state {i}/{len(script.steps)}: {step.action} {step.part} -> {step.result}", _write_state_scan,
                    tmp, opts.camera, i, specs, T_tt_root, members, n_views, scan_seed)

        say("skeleton: simulated demonstrator")
        session = simulate_session([s.action for s in script.steps], subject=subject, seed=seed, rate_hz=opts.rate_hz)
        skeleton_name = write_skeleton_stream(tmp, session.stream)
        results = run.results(say)

        views: dict[str, tuple[View, ...]] = {}
        placements: dict[str, np.ndarray] = {}
        for (spec, T_tt_obj, *_), entries in zip(object_jobs, results[:len(object_jobs)], strict=True):
            placements[spec.id] = T_tt_obj
            views[spec.id] = entries
        camera, turntable = tt.rig()
        meta = DemoMeta(
            simulated=True, rate_hz=opts.rate_hz, camera=camera, turntable=turntable,
            skeleton=SkeletonInfo(skeleton_name, opts.rate_hz, tuple(session.names),
                                  camera="horizontal, facing the demonstrator"),
            views=views, placements=placements, states=tuple(results[len(object_jobs):]),
        )
        truth = DemoTruth(
            scenario=str(scenario), subject=subject, seed=seed,
            objects={oid: (cat.get(oid).kind, placements[oid]) for oid in ids},
            steps=tuple(TruthStep(i, step.action, step.tool, step.part, step.reference, step.result, step.state.matrix,
                                  root, T_tt_root, members)
                        for (i, _, T_tt_root, members, *_), step, (root, _) in zip(state_jobs, script.steps, poses, strict=True)),
            segments=tuple(TruthSegment(int(a), int(b), act, float(session.t[a]), float(session.t[min(b, len(session.t)) - 1]))
                           for a, b, act in session.segments),
            script=script.to_json(),
        )
        write_meta(tmp, meta)
        write_truth(tmp, truth)
    return DemoResult(path=target, objects=tuple(ids), steps=len(script.steps), samples=int(len(session.t)))


def _scan_jobs(script: SkillScript, cat: Catalogue, ids: list[str], opts: DemoOptions, seed: int) -> tuple[
    list[tuple[ObjectSpec, np.ndarray, int, float, int]], list[tuple[str, dict[str, np.ndarray]]],
    list[tuple[int, dict[str, ObjectSpec], np.ndarray, dict[str, np.ndarray], int, int]],
]:
    """The scans to make: per object (spec, placement, views, start angle, seed), the assembly
    poses, per state (step, member specs, T_turntable_root, members, views, seed).

    Every random draw is made here, in the order a scan-by-scan run makes them (per object a
    start angle then a scan seed, then per state a scan seed), so the scans can run in any order.
    """
    rng = np.random.default_rng(seed)
    object_jobs = []
    for oid in ids:
        spec = cat.get(oid)
        n = _views_for(spec, opts)
        start = float(rng.uniform(0.0, 2.0 * np.pi / n))
        object_jobs.append((spec, resting_pose(spec), n, start, int(rng.integers(2**31 - 1))))
    poses = _assembly_poses(script)
    state_jobs = []
    for i, (root, members) in enumerate(poses, start=1):
        T_tt_root = _assembly_rest(cat, root, members)
        specs = {m: cat.get(m) for m in members}
        state_jobs.append((i, specs, T_tt_root, members, opts.state_views, int(rng.integers(2**31 - 1))))
    return object_jobs, poses, state_jobs


class _Jobs:
    """Scan jobs run on a pool (submitted at once) or, without one, one after the other at collection."""

    def __init__(self, pool: Executor | None) -> None:
        self.pool = pool
        self.jobs: list[tuple[str, Callable[..., Any], tuple[Any, ...]]] = []
        self.futures: list[Future[Any]] = []

    def add(self, label: str, fn: Callable[..., Any], *args: Any) -> None:
        self.jobs.append((label, fn, args))
        if self.pool is not None:
            self.futures.append(self.pool.submit(fn, *args))

    def results(self, say: Callable[[str], None]) -> list[Any]:
        out = []
        try:
            for k, (label, fn, args) in enumerate(self.jobs):
                say(label)
                out.append(self.futures[k].result() if self.pool is not None else fn(*args))
        finally:
            # after a failure: drop the scans not yet started and let the running ones end, so
            # none writes into the temporary folder once it is removed
            for f in self.futures:
                f.cancel()
            wait(self.futures)
        return out


def _write_object_views(
    tmp: Path, camera: RGBDCamera, spec: ObjectSpec, T_tt_obj: np.ndarray, n: int, start: float, scan_seed: int
) -> tuple[View, ...]:
    """Scan one object over ``n`` angles from ``start`` (rad) and write its extracted views (a worker job)."""
    tt = Turntable(camera=camera).scanning()
    body = Body(object_mesh(spec), T_tt_obj, spec.id, shininess(spec))
    frames, angles = tt.scan([body], n, seed=scan_seed, start=start)
    entries = []
    for k, (view, angle) in enumerate(zip(object_views(tt, frames, angles), angles, strict=True)):
        if len(view) == 0:
            continue  # nothing above the plate in this view (every point of a flat part dropped)
        entries.append(View(write_view(tmp, spec.id, k, view), float(angle)))
    return tuple(entries)


def _write_state_scan(
    tmp: Path, camera: RGBDCamera, i: int, specs: dict[str, ObjectSpec], T_tt_root: np.ndarray,
    members: dict[str, np.ndarray], n_views: int, scan_seed: int,
) -> StateModel:
    """Scan and fuse the assembled part after step ``i`` (members at T_root_member); its meta entry (a worker job)."""
    tt = Turntable(camera=camera).scanning()
    bodies = [Body(object_mesh(specs[m]), T_tt_root @ T, m, shininess(specs[m])) for m, T in members.items()]
    frames, angles = tt.scan(bodies, n_views, seed=scan_seed)
    views = object_views(tt, frames, angles)
    keep = [k for k, v in enumerate(views) if len(v)]
    # the simulated motor's angles are exact: fused by them, as Table 5's models are (the per-view
    # ICP refinement only drifts the small near-symmetric parts; docs/perception.md)
    model = fuse_views([views[k] for k in keep], angles[keep], tt.T_cam_top(0.0), refine_icp=False)
    rel = write_state(tmp, i, model)
    return StateModel(i, rel, views=len(keep), angles_rad=tuple(float(angles[k]) for k in keep))


def shininess(spec: ObjectSpec) -> float:
    """How shiny the simulated object is (0 matte .. 1 mirror)."""
    return 0.3 if spec.kind == "tool" else 0.0  # tools have metal parts that glint


def _assembly_rest(cat: Catalogue, root: str, members: dict[str, np.ndarray]) -> np.ndarray:
    """T_turntable_root: the root part at its own resting pose, lifted if a member reaches lower."""
    T = resting_pose(cat.get(root))
    lowest = min(float((np.asarray(object_mesh(cat.get(m)).vertices) @ (T @ Tm)[:3, :3].T + (T @ Tm)[:3, 3])[:, 2].min())
                 for m, Tm in members.items())
    if lowest < 0.0:
        T = T.copy()
        T[2, 3] -= lowest
    return T


def composite_bodies(cat: Catalogue, script: SkillScript, name: str) -> tuple[list[Body], np.ndarray]:
    """Bodies of assembled part ``name`` (cp<i>) on the turntable -> (bodies, T_turntable_root)."""
    results = [s.result for s in script.steps]
    if name not in results:
        raise InputError(f"unknown assembled part '{name}'; known: {', '.join(results)}")
    root, members = _assembly_poses(script)[results.index(name)]
    T_tt_root = _assembly_rest(cat, root, members)
    bodies = [Body(object_mesh(cat.get(m)), T_tt_root @ T, m, shininess(cat.get(m))) for m, T in members.items()]
    return bodies, T_tt_root
