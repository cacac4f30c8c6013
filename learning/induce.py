"""From a demonstration folder (``perception.demofolder``) to a skill script (paper Eq. 24).

Objects come from running the recogniser on the turntable scans, actions from spotting the
skeleton stream, states from registering the part models into the model of the assembled part
after each action. ``truth.json`` is never opened.

Which part and reference a step has (the rule, also in docs/primitives.md):

1. The *base* is the largest recognised part (by model extent): everything is assembled on it
   and a composite ``cp<i>`` has its frame.
2. Model i-1 is registered onto model i (model 0 = the base alone). If enough points of model
   i-1 are gone (and at least half as many as are new: a joining part only hides a little of
   what it lands on) and an assembled part's last estimated place is near them, that part moved
   (hammered, wrenched, screwed): it is the part of step i. Otherwise, if enough points are
   new, a part joined: the not yet assembled part whose model best explains the new points.
   Otherwise (little changed, e.g. wrenching by a symmetric angle) the part of step i-1.
3. A part that joins takes the latest composite ``cp<i-1>`` as reference (the base in step 1);
   a part already assembled keeps the reference of the step that placed it.
4. With the part known, the step's action is decided again by the Bayesian model with that part
   as evidence (inserting and aligning look alike in motion; the part tells them apart).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import Executor, Future
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from domains.catalogue import Catalogue
from domains.errors import InputError, RecognitionError
from domains.skills import Skill, SkillScript
from domains.state import AssemblyState
from domains.vocabulary import THREAD_ACTIONS, TOOL_FOR_ACTION
from learning.segmenting import SpottedAction, spot_actions
from perception.demofolder import DemoMeta

FloatArray = NDArray[np.float64]

#: Points of the model after a step farther than this from the model before it are "new" (m).
CHANGE_DISTANCE = 0.003
#: Fewer new points than this share of the smallest part model means "nothing joined or moved".
MIN_CHANGE_SHARE = 0.15
#: A part moved (not joined) when the points gone are at least this share of the points new.
MOVED_SHARE = 0.5


@dataclass(frozen=True)
class TurntableObject:
    """One object shown on the turntable: its views (camera frame) and turntable angles (rad)."""

    folder: str
    views: tuple[FloatArray, ...]
    angles: tuple[float, ...]
    #: T_turntable_object when the rig recorded how the object was placed; identity otherwise
    #: (the model frame is then the turntable marker frame, as in the paper).
    frame: FloatArray = field(default_factory=lambda: np.eye(4))


@dataclass(frozen=True)
class Demonstration:
    """What ``pad learn`` reads from a demonstration folder (never ``truth.json``)."""

    path: Path
    meta: DemoMeta
    objects: tuple[TurntableObject, ...]
    stream: Any  # perception.skeleton.SkeletonStream
    states: tuple[FloatArray, ...]  # model after step i (turntable frame), i = 1..n
    T_cam_turntable: FloatArray


@dataclass(frozen=True)
class RecognisedObject:
    """A turntable object as the recogniser decided: id, kind, confidence in [0, 1]."""

    folder: str
    name: str
    kind: str
    confidence: float
    scores: Mapping[str, float] = field(default_factory=dict)


# ------------------------------------------------------------------------------ reading


def read_demo_folder(path: str | os.PathLike[str]) -> Demonstration:
    """Read a demonstration folder (``perception.demofolder``): views, skeleton and states, all loaded.

    Everything is read here, so a bad folder fails before any work; ``truth.json`` is not opened.
    """
    from perception.demofolder import read_folder

    folder = read_folder(path)
    meta = folder.meta
    objects = [
        TurntableObject(oid, tuple(np.asarray(v, dtype=float) for v in folder.load_views(oid)),
                        tuple(float(v.angle_rad) for v in folder.views(oid)), meta.placements.get(oid, np.eye(4)))
        for oid in folder.objects
    ]
    stream = folder.load_skeleton()
    states = tuple(np.asarray(s, dtype=float) for s in folder.load_states())
    return Demonstration(folder.path, meta, tuple(objects), stream, states, meta.camera.T_cam_turntable)


def object_model(obj: TurntableObject, T_cam_turntable: FloatArray) -> FloatArray:
    """The object's model: its views fused in the turntable frame by their known angles."""
    from perception.modelling import fuse_views

    # known angles only: per-view ICP drifts on small symmetric parts (docs/perception.md)
    return fuse_views(list(obj.views), list(obj.angles), T_cam_turntable, refine_icp=False)


# ------------------------------------------------------------------------------ objects


def recognise_objects(
    demo: Demonstration, find: Callable[[FloatArray], Sequence[Any]], catalogue: Catalogue
) -> list[RecognisedObject]:
    """Decide what each turntable object is by running ``find`` (a Recognizer's) on its views.

    The decision is the id with the largest summed best score over the views; confidence is
    its share of all summed scores. Two folders never get the same id: the less confident one
    takes its next best. Folders nothing matched are left out (RecognitionError if all are).
    """
    ranked: list[tuple[str, list[tuple[str, float]], float]] = []
    for obj in demo.objects:
        totals: dict[str, float] = {}
        for view in obj.views:
            best: dict[str, float] = {}
            for det in find(view):
                best[det.name] = max(best.get(det.name, 0.0), float(det.score))
            for k, v in best.items():
                totals[k] = totals.get(k, 0.0) + v
        if not totals:
            continue  # nothing matched: the object takes no part (reported by the caller)
        order = sorted(totals.items(), key=lambda kv: -kv[1])
        ranked.append((obj.folder, order, sum(totals.values())))
    taken: set[str] = set()
    out: dict[str, RecognisedObject] = {}
    for folder, order, total in sorted(ranked, key=lambda r: -(r[1][0][1] / r[2])):
        choice = next(((n, s) for n, s in order if n not in taken), None)
        if choice is None:
            raise RecognitionError(f"turntable object '{folder}': every candidate is taken by another object")
        taken.add(choice[0])
        kind = catalogue.get(choice[0]).kind
        out[folder] = RecognisedObject(folder, choice[0], kind, choice[1] / total, dict(order))
    if not out:
        raise RecognitionError("no turntable object was recognised in its scans")
    return [out[o.folder] for o in demo.objects if o.folder in out]


# ------------------------------------------------------------------------------ states


RegisterFn = Callable[[FloatArray, FloatArray, int], tuple[FloatArray, float]]
EstimateFn = Callable[..., tuple[FloatArray, float]]


def default_register(source: FloatArray, target: FloatArray, seed: int) -> tuple[FloatArray, float]:
    """perception.registration.register -> (T_target_source, fitness)."""
    from perception.registration import register

    reg = register(source, target, seed=seed)
    return np.asarray(reg.transform, dtype=float), float(reg.fitness)


def default_estimate(
    part: FloatArray, reference: FloatArray, assembled: FloatArray, **kw: Any
) -> tuple[FloatArray, float]:
    """perception.state.estimate_state -> (T_reference_part, fitness)."""
    from perception.state import estimate_state

    est = estimate_state(part, reference, assembled, **kw)
    return np.asarray(est.matrix, dtype=float), float(est.fitness)


def _xyz(cloud: FloatArray) -> FloatArray:
    return np.asarray(cloud, dtype=float)[:, :3]


def _extent(cloud: FloatArray) -> float:
    p = _xyz(cloud)
    return float(np.linalg.norm(p.max(axis=0) - p.min(axis=0)))


def changed_points(before: FloatArray, after: FloatArray, T_after_before: FloatArray) -> FloatArray:
    """Points of ``after`` farther than CHANGE_DISTANCE from ``before`` mapped by T_after_before."""
    b = _xyz(before) @ T_after_before[:3, :3].T + T_after_before[:3, 3]
    d, _ = cKDTree(b).query(_xyz(after), k=1)
    return np.asarray(after)[d > CHANGE_DISTANCE]


class _Registrations:
    """``register`` calls, computed ahead on worker processes where the walk over the steps does not
    decide their inputs (each call is deterministic, so the results are the same as in turn)."""

    def __init__(self, register: RegisterFn, pool: Executor | None) -> None:
        self.register, self.pool = register, pool
        self._ahead: dict[tuple[int, int, int], Future[tuple[FloatArray, float]]] = {}

    def ahead(self, source: FloatArray, target: FloatArray, seed: int) -> None:
        """Start register(source, target, seed) on the pool (no-op without one)."""
        if self.pool is None:
            return
        try:
            self._ahead[(id(source), id(target), seed)] = self.pool.submit(self.register, source, target, seed)
        except RuntimeError:  # the pool is shut down or broken: compute in this process instead
            self.pool = None

    def __call__(self, source: FloatArray, target: FloatArray, seed: int) -> tuple[FloatArray, float]:
        fut = self._ahead.pop((id(source), id(target), seed), None)
        if fut is not None:
            try:
                return fut.result()
            except (OSError, RuntimeError):  # a worker died (BrokenProcessPool): compute it here
                self.pool = None
        return self.register(source, target, seed)

    def many(self, calls: Sequence[tuple[FloatArray, FloatArray, int]]) -> list[tuple[FloatArray, float]]:
        """Several calls at once, side by side on the pool."""
        for source, target, seed in calls:
            self.ahead(source, target, seed)
        return [self(source, target, seed) for source, target, seed in calls]


class _Steps:
    """What induction knows of the parts as it walks the steps: their models and frames, where
    each assembled part was last estimated, the reference that placed it, the composites' frames."""

    def __init__(self, models: dict[str, FloatArray], frames: dict[str, FloatArray], base: str,
                 register: _Registrations) -> None:
        self.models, self.frames, self.base, self.register = models, frames, base, register
        self.min_change = MIN_CHANGE_SHARE * min(len(m) for m in models.values())
        self.placed_ref: dict[str, str] = {}  # part -> reference of the step that placed it
        self.state_of: dict[str, FloatArray] = {}
        self.composite_frame: dict[str, FloatArray] = {}  # cp<i> -> T_turntable_base within state model i

    def _centre_in_base(self, p: str) -> FloatArray:
        """Centre of part p's model in the base frame, at its last estimated state."""
        T = self.state_of[p] @ np.linalg.inv(self.frames[p])
        return np.asarray(T[:3, :3] @ _xyz(self.models[p]).mean(axis=0) + T[:3, 3])

    def part_of(self, i: int, previous_model: FloatArray, model: FloatArray, prev_part: str | None,
                s: int) -> str:
        """The part step i acted on (rule 2 of the module's docstring)."""
        T_ab, _ = self.register(previous_model, model, s)
        grown = changed_points(previous_model, model, T_ab)  # points that are new after step i
        gone = changed_points(model, previous_model, np.asarray(np.linalg.inv(T_ab), dtype=float))  # no longer there
        placed = list(self.placed_ref)
        # a joining part also hides a little of what it lands on; a moved part leaves about as
        # much behind as it shows in its new place
        if i > 1 and placed and len(gone) >= self.min_change and len(gone) >= MOVED_SHARE * len(grown):
            # a part of the assembly moved: the one whose estimated place is nearest what vanished
            c = np.linalg.inv(self.composite_frame[f"cp{i - 1}"]) @ np.r_[_xyz(gone).mean(axis=0), 1.0]
            near = {p: float(np.linalg.norm(self._centre_in_base(p) - c[:3])) for p in placed}
            best = min(near, key=lambda p: near[p])
            if near[best] < max(0.03, _extent(self.models[best])):
                return best
        if len(grown) >= self.min_change:
            # a part joined: the unplaced part whose model best explains the new points
            parts = [p for p in self.models if p != self.base]
            candidates = [p for p in parts if p not in self.placed_ref] or parts
            regs = self.register.many([(self.models[c], grown, s + 1) for c in candidates])
            fits = {c: fit for c, (_, fit) in zip(candidates, regs, strict=True)}
            return max(fits, key=lambda c: fits[c])
        if prev_part is not None:
            return prev_part
        raise InputError(f"step {i}: the model after the first action shows no new part")

    def reference_of(self, part: str, i: int) -> str:
        """Rule 3: a joining part takes cp<i-1> (the base in step 1); a placed part keeps its own."""
        if part not in self.placed_ref:
            self.placed_ref[part] = f"cp{i - 1}" if i > 1 else self.base
        return self.placed_ref[part]


def induce(
    demo: Demonstration,
    objects: Sequence[RecognisedObject],
    actions: Sequence[SpottedAction],
    catalogue: Catalogue,
    *,
    register: RegisterFn = default_register,
    estimate: EstimateFn = default_estimate,
    relabel: Callable[[SpottedAction, str], tuple[str, float]] | None = None,
    seed: int = 0,
    pool: Executor | None = None,
) -> SkillScript:
    """The skill script of one demonstration from its recognised objects and spotted actions.

    relabel(action, part) -> (action, posterior): re-decides each step's action once its part
    is known (see :func:`part_relabeler`); None keeps the spotted one. pool: worker processes
    that run the registrations the steps do not decide (model i-1 onto model i, the base onto
    model i, the candidate parts onto the new points) beside the state estimates; ``register``
    must then be picklable (a module-level function). The script is the same with or without it.
    """
    if len(actions) != len(demo.states):
        raise InputError(f"{len(actions)} actions for {len(demo.states)} state models")
    by_folder = {o.folder: o for o in demo.objects}
    parts = [o for o in objects if o.kind == "part"]
    if len(parts) < 2:
        raise InputError(f"recognised {len(parts)} part(s) on the turntable; an assembly needs at least two")
    models = {o.name: object_model(by_folder[o.folder], demo.T_cam_turntable) for o in parts}
    frames = {o.name: by_folder[o.folder].frame for o in parts}
    conf = {o.name: o.confidence for o in objects}
    base = max(parts, key=lambda o: _extent(models[o.name])).name
    reg = _Registrations(register, pool)
    for i, model in enumerate(demo.states, start=1):  # the loop asks for these in this order
        before = models[base] if i == 1 else demo.states[i - 2]
        reg.ahead(before, model, seed + 97 * i)
        reg.ahead(models[base], model, seed + 97 * i + 3)
    known = _Steps(models, frames, base, reg)
    rate = float(getattr(demo.stream, "rate_hz", 20.0))
    previous_model, prev_part = models[base], None
    steps: list[Skill] = []
    for i, (act, model) in enumerate(zip(actions, demo.states, strict=True), start=1):
        s = seed + 97 * i
        part = known.part_of(i, previous_model, model, prev_part, s)
        reference = known.reference_of(part, i)
        if reference == base:
            ref_model, ref_frame = models[base], frames[base]
        else:
            ref_model, ref_frame = demo.states[int(reference[2:]) - 1], known.composite_frame[reference]
        sym = catalogue.get(part).symmetry if part in catalogue else None
        # A part the action drives along its thread: its turn follows from its slide.
        pitch = catalogue.get(part).thread_pitch if part in catalogue and act.action in THREAD_ACTIONS else None
        matrix, fitness = estimate(
            models[part], ref_model, model, previous=known.state_of.get(part),
            symmetry=None if sym is None or sym.is_none else sym,
            part_frame=frames[part], reference_frame=ref_frame, seed=s + 2,
            **({} if pitch is None else {"thread_pitch": pitch}),
        )
        known.state_of[part] = matrix
        T_base, _ = reg(models[base], model, s + 3)
        known.composite_frame[f"cp{i}"] = T_base @ frames[base]
        if relabel is not None:
            # Eq. 8-13 again with the step's own part evidence (the part the models show acted on)
            label, post = relabel(act, part)
            act = SpottedAction(act.start, act.end, label, post, act.posteriors)
        tool = TOOL_FOR_ACTION.get(act.action)
        steps.append(Skill(
            action=act.action, tool=tool, part=part, reference=reference, result=f"cp{i}",
            state=AssemblyState(matrix),
            confidence={"action": round(act.confidence, 4), "part": round(conf.get(part, 0.0), 4),
                        "tool": None if tool is None else round(conf.get(tool, 0.0), 4)},
            extra={"segment_s": [round(act.start / rate, 3), round(act.end / rate, 3)],
                   "state_fitness": round(fitness, 4)},
        ))
        previous_model, prev_part = model, part
    return _script(steps, demo, objects, base, seed)


def _script(steps: list[Skill], demo: Demonstration, objects: Sequence[RecognisedObject], base: str,
            seed: int) -> SkillScript:
    """The skill script of the steps: its objects (tools the steps use included) and its meta."""
    objs: dict[str, str] = {o.name: o.kind for o in objects}
    recognised_folders = {o.folder for o in objects}
    for st in steps:
        if st.tool is not None:
            objs.setdefault(st.tool, "tool")
    seen_tools = {o.name for o in objects if o.kind == "tool"}
    unknown_tools = sorted(t for t in {st.tool for st in steps if st.tool} if t not in seen_tools)
    unseen = sorted(o.folder for o in demo.objects if o.folder not in recognised_folders)
    meta: dict[str, Any] = {
        "source": str(demo.path), "base": base, "seed": seed, "folders_not_recognised": unseen,
        "objects_recognised": {o.folder: {"id": o.name, "confidence": round(o.confidence, 4)} for o in objects}}
    if unknown_tools:
        meta["tools_not_seen"] = unknown_tools
    return SkillScript(steps=steps, objects=objs, meta=meta)


@dataclass(frozen=True)
class LearnedDemonstration:
    """One demonstration learned: what was recognised, what was spotted, the skill script."""

    demo: Demonstration
    objects: tuple[RecognisedObject, ...]
    actions: tuple[SpottedAction, ...]
    script: SkillScript


#: The stages of :func:`learn_demonstration`, in order (progress reporting names them).
LEARN_STAGES = ("recognising objects", "spotting actions", "estimating assembly states")


def learn_demonstration(
    demo: Demonstration,
    find: Callable[[FloatArray], Sequence[Any]],
    recognizer: Any,
    catalogue: Catalogue,
    *,
    seed: int = 0,
    stage: Callable[[int], None] | None = None,
    pool: Executor | None = None,
) -> LearnedDemonstration:
    """Recognise the objects, spot the actions with their evidence, induce the states (paper 3.3-3.5).

    ``find`` is a Recognizer's, ``recognizer`` an ActionRecognizer
    (:func:`learning.action_models.action_recognizer`); ``stage(k)`` is called as stage k of
    :data:`LEARN_STAGES` starts; ``pool``: worker processes for the registrations (see :func:`induce`).
    """
    from learning.action_models import object_evidence, part_relabeler

    started = stage if stage is not None else (lambda _k: None)
    started(0)
    objects = recognise_objects(demo, find, catalogue)
    started(1)
    part_probs, tool_probs = object_evidence(objects)
    spotted = spot_actions(demo.stream, recognizer, len(demo.states), part_probs, tool_probs)
    started(2)
    script = induce(demo, objects, spotted, catalogue, relabel=part_relabeler(recognizer.priors), seed=seed,
                    pool=pool)
    return LearnedDemonstration(demo, tuple(objects), tuple(spotted), script)
