"""``import_bag``: a recording of the PAD rig -> the demonstration folder ``pad learn`` reads.

The steps, each its own function: the rig calibration; which topic plays which role; which
scans show which object or state; how depth images become clouds; then the folder is written
through ``perception.demofolder`` (views, state models, skeleton, meta.json with the import's
account in ``imported``).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from domains.errors import BagError
from perception.bags.decoders import (
    ARRAYS,
    CAMERA_INFO,
    IMAGE,
    JOINT_STATE,
    POINTCLOUD2,
    SCALARS,
    STRING,
    camera_info_intrinsics,
    frame_id,
    stamp_ns,
)
from perception.bags.reader import Bag, BagPath, BagSummary, bag_paths, static_tf
from perception.bags.scans import Scan, ScanInputs, write_scans
from perception.bags.selections import Selection, annotated
from perception.bags.streams import angle_track, skeleton_stream
from perception.clouds import Intrinsics
from perception.demofolder import (
    DemoMeta,
    RigCamera,
    RigTurntable,
    SkeletonInfo,
    building,
    peek_meta,
    placements_from_json,
    write_meta,
    write_skeleton_stream,
)

#: ``meta.json["imported"]["format"]`` of a folder this importer wrote (it may replace one).
IMPORT_FORMAT = "pad.bag-import/1"
#: The paper rig's plate radius (m), used when the rig file does not give one.
DEFAULT_RADIUS_M = 0.16
_RIG = "the rig calibration"


@dataclass(frozen=True)
class ImportOptions:
    """What the bag's topics are and how its scans map onto the folder (``pad import-bag`` options).

    rig: the calibration, a JSON object with ``camera.T_cam_turntable`` (4x4, m) and optionally
    ``camera.intrinsics``, ``turntable.radius_m`` and ``placements`` (a ``meta.json`` of ``pad
    demonstrate`` is one). Topics left None are found by message type (``docs/bags.md``).
    """

    rig: Mapping[str, Any]
    objects: tuple[tuple[str, Selection], ...] = ()
    states: tuple[Selection, ...] = ()
    label_topic: str | None = None
    scan_topic: str | None = None
    color_topic: str | None = None
    info_topic: str | None = None
    skeleton_topic: str | None = None
    angle_topic: str | None = None
    joints: tuple[str, ...] | None = None
    clock: str = "header"
    extract: bool = True
    max_views: int = 12
    turntable_frame: str = "turntable"
    radius_m: float | None = None
    #: (camera frame, turntable frame): take T_cam_turntable from the bag's /tf_static instead
    tf_frames: tuple[str, str] | None = None


@dataclass(frozen=True)
class ImportResult:
    """What was written: folder, views per object, states, skeleton samples and channels, topics used."""

    path: Path
    bag: Path
    objects: Mapping[str, int]
    states: int
    samples: int
    channels: tuple[str, ...]
    topics: Mapping[str, str | None]
    notes: tuple[str, ...] = field(default=())


def read_rig(path: str | os.PathLike[str], *, need_transform: bool = True) -> dict[str, Any]:
    """A rig calibration JSON (``camera.T_cam_turntable`` unless taken from tf); BagError if unusable.

    Its ``camera``, ``turntable`` and ``placements`` are checked as a demonstration folder's
    meta.json blocks are (``perception.demofolder``).
    """
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise BagError(f"{p}: no such rig file") from None
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as err:
        raise BagError(f"{p}: not a readable JSON rig file ({err})") from None
    if not isinstance(data, dict) or (data.get("camera") is not None and not isinstance(data["camera"], dict)):
        raise BagError(f"{p}: a rig file is a JSON object with a camera object (camera.T_cam_turntable, 4x4)")
    if "T_cam_turntable" not in (data.get("camera") or {}) and need_transform:
        raise BagError(f"{p}: a rig file needs camera.T_cam_turntable (4x4, the turntable frame in the camera frame)")
    _rig_blocks(data, str(p))
    return data


def _rig_blocks(rig: Mapping[str, Any], where: str) -> tuple[RigCamera, RigTurntable, dict[str, np.ndarray]]:
    """The rig's camera (identity T_cam_turntable when it comes from tf), turntable and placements."""
    cam = rig.get("camera") or {}
    camera = RigCamera.from_json({"T_cam_turntable": np.eye(4).tolist(), **cam} if isinstance(cam, dict) else cam, where)
    tt = rig.get("turntable")
    turntable = RigTurntable.from_json(tt, where) if tt is not None else RigTurntable()
    return camera, turntable, placements_from_json(rig.get("placements"), where)


def _prepare_out(out: Path) -> bool:
    """True when ``out`` is a previous import to replace; refuses anything else that holds files."""
    if not out.exists():
        return False
    if not out.is_dir():
        raise BagError(f"{out}: exists and is not a folder; choose another --out")
    if not any(out.iterdir()):
        return False
    meta = peek_meta(out)
    imported = meta.get("imported") if meta is not None else None
    if isinstance(imported, dict) and imported.get("format") == IMPORT_FORMAT:
        return True
    raise BagError(f"{out}: exists, is not empty and was not written by pad import-bag; choose another --out")


def import_bag(bag: BagPath, out: str | os.PathLike[str], options: ImportOptions,
               progress: Callable[[str], None] | None = None) -> ImportResult:
    """Convert a recording into a demonstration folder at ``out`` (``perception.demofolder``).

    ``out`` must be absent, empty, or a previous import (replaced as a whole). The folder is
    built in a hidden sibling and renamed into place, so an interrupted import leaves nothing.
    """
    say = progress or (lambda _m: None)
    opts = options
    if opts.clock not in ("header", "bag"):
        raise BagError(f"unknown clock '{opts.clock}'; known: header, bag")
    cam = opts.rig.get("camera")
    if not (isinstance(cam, dict) and "T_cam_turntable" in cam) and opts.tf_frames is None:
        raise BagError("the rig calibration needs camera.T_cam_turntable (give --rig FILE.json, or --tf CAMERA:TURNTABLE)")
    camera, turntable, placements = _rig_blocks(opts.rig, _RIG)
    radius = float(opts.radius_m if opts.radius_m is not None else
                   turntable.radius_m if turntable.radius_m is not None else DEFAULT_RADIUS_M)
    turntable = replace(turntable, radius_m=radius)
    target = Path(out)
    again = _prepare_out(target)
    paths = bag_paths(bag)
    b = Bag(paths)
    notes: list[str] = []
    try:
        if opts.tf_frames is not None:
            camera = replace(camera, T_cam_turntable=static_tf(b, *opts.tf_frames), tf_frames=opts.tf_frames)
        plan = _plan(b, opts, camera, radius, say)
        if plan.inputs.intrinsics is not None:
            camera = replace(camera, intrinsics=plan.inputs.intrinsics)
        angles = angle_track(b, plan.topics["angle"], opts.clock) if plan.topics["angle"] else None
        with building(target, replace=again) as tmp:
            views, states = write_scans(b, tmp, plan.chosen, angles, plan.inputs, notes, say)
            say("skeleton")
            stream = skeleton_stream(b, str(plan.topics["skeleton"]), opts.joints, opts.clock, notes)
            skeleton_name = write_skeleton_stream(tmp, stream)
            kept = [o for o in plan.ids if views.get(o)]
            notes += [f"object {o}: no scan kept a point on the turntable; left out" for o in plan.ids if o not in kept]
            if len(kept) < 2:
                raise BagError(f"{b.path}: only {len(kept)} object(s) kept points on the turntable "
                               f"({', '.join(kept) or 'none'}); check the rig calibration or use --no-extract")
            rate = round(stream.rate_hz, 6)
            write_meta(tmp, DemoMeta(
                simulated=False, rate_hz=rate, camera=camera, turntable=turntable,
                skeleton=SkeletonInfo(skeleton_name, rate, stream.names, topic=str(plan.topics["skeleton"])),
                views={o: views[o] for o in kept},
                placements={o: placements[o] for o in kept if o in placements},
                states=tuple(states),
                imported={
                    "format": IMPORT_FORMAT,
                    "bag": str(paths[0].resolve()) if len(paths) == 1 else [str(p.resolve()) for p in paths],
                    "ros": b.ros, "start_ns": b.start_ns, "clock": opts.clock, "topics": plan.topics,
                    "objects": {o: s.describe() for o, s in plan.objects}, "states": [s.describe() for s in plan.states],
                    "extract": opts.extract, "max_views": opts.max_views, "notes": notes,
                },
            ))
    finally:
        b.close()
    return ImportResult(target, b.path, {o: len(views[o]) for o in kept}, len(states), len(stream),
                        stream.names, plan.topics, tuple(notes))


@dataclass(frozen=True)
class _Plan:
    """What to read: the topic of each role, the objects and states selected, their scans, how to decode them."""

    topics: dict[str, str | None]
    objects: list[tuple[str, Selection]]
    states: list[Selection]
    chosen: list[Scan]
    inputs: ScanInputs

    @property
    def ids(self) -> list[str]:
        return [oid for oid, _ in self.objects]


def _plan(b: Bag, opts: ImportOptions, camera: RigCamera, radius: float, say: Callable[[str], None]) -> _Plan:
    """Roles, selections and the scans each selection keeps; every check that needs no decoding."""
    summary = b.summary(times=False)
    topics_used, objects, states = _selections(b, summary, opts)
    scan_topic = topics_used["scans"]
    selections = [(f"object:{oid}", sel) for oid, sel in objects] + [(f"state:{i}", sel) for i, sel in enumerate(states, 1)]
    for _g, sel in selections:
        if sel.topic is not None:
            info = summary.topic(sel.topic)
            if info.msgtype not in (POINTCLOUD2, IMAGE):
                raise BagError(f"{sel.topic}: is {info.msgtype}; scans must be PointCloud2 or a depth Image")
    scan_topics = sorted({name for _g, sel in selections if (name := sel.topic or scan_topic) is not None})
    image_topics = [t for t in scan_topics if summary.topic(t).msgtype == IMAGE]
    color_topic, info_topic, intr = _image_inputs(b, summary, opts, image_topics, camera)
    topics_used.update({"color": color_topic, "camera_info": info_topic})
    say("reading scan times")
    chosen = _choose_scans(b, opts, selections, scan_topic, scan_topics, objects, states)
    inputs = ScanInputs(image_topics, color_topic, intr, camera.T_cam_turntable, radius, opts.extract,
                        opts.turntable_frame, opts.clock)
    return _Plan(topics_used, objects, states, chosen, inputs)


def _selections(b: Bag, summary: BagSummary, opts: ImportOptions) -> tuple[dict[str, str | None], list[tuple[str, Selection]], list[Selection]]:
    """The topic of each role, and the objects' and states' selections (options, else annotations)."""
    objects, states = list(opts.objects), list(opts.states)
    needs_default = not (objects or states) or any(s.topic is None for _, s in objects) or any(s.topic is None for s in states)
    topics_used = _resolve_topics(summary, opts, needs_default)
    label_topic = topics_used["labels"]
    if label_topic is not None and (opts.label_topic is not None or not (objects or states)):
        lab_obj, lab_states = annotated(b, label_topic, opts.clock)
        given = {oid for oid, _ in objects}
        objects += [(oid, s) for oid, s in lab_obj if oid not in given]
        states = states or lab_states
    else:
        topics_used["labels"] = None
    ids = [oid for oid, _ in objects]
    dup = sorted({i for i in ids if ids.count(i) > 1})
    if dup:
        raise BagError(f"object(s) {', '.join(dup)} given twice; one window or topic per object")
    if len(objects) < 2:
        raise BagError(f"{b.path}: {len(objects)} object(s) selected; pad learn needs the scans of at least two "
                       "(--object ID=START:END, or 'object ID' annotations)")
    if not states:
        raise BagError(f"{b.path}: no state scans selected (--state START:END per action, or 'state' annotations)")
    return topics_used, objects, states


def _only(summary: BagSummary, names: Sequence[str], what: str, option: str) -> str | None:
    """The one candidate topic, None when there is none; BagError when several could be meant."""
    if len(names) > 1:
        raise BagError(f"{summary.path}: several topics could be {what}: {', '.join(names)}; choose one with {option}")
    return names[0] if names else None


def _resolve_topics(summary: BagSummary, opts: ImportOptions, need_scans: bool) -> dict[str, str | None]:
    """Every role's topic: the one given (type checked), else found by message type and name."""
    def given(name: str | None, types: Sequence[str], what: str) -> str | None:
        if name is None:
            return None
        t = summary.topic(name)
        if t.msgtype not in types:
            raise BagError(f"{name}: is {t.msgtype}; {what} must be {' or '.join(types)}")
        return name

    def named(n: str, *words: str) -> bool:
        low = n.lower()
        return any(w in low for w in words)

    labels = given(opts.label_topic, (STRING,), "the annotation topic") or _only(
        summary, [n for n in summary.of_type(STRING) if named(n.rsplit("/", 1)[-1], "label", "annotation")],
        "the annotation topic", "--labels")
    scans = given(opts.scan_topic, (POINTCLOUD2, IMAGE), "the scan topic")
    if scans is None and need_scans:
        clouds = summary.of_type(POINTCLOUD2)
        depths = [n for n in summary.of_type(IMAGE) if named(n, "depth")]
        scans = _only(summary, clouds or depths, "the scan topic", "--scans")
        if scans is None:
            raise BagError(f"{summary.path}: no PointCloud2 or depth Image topic to take the scans from; topics: "
                           f"{', '.join(f'{t.name} ({t.msgtype})' for t in summary.topics) or 'none'}")
    angle = given(opts.angle_topic, (*SCALARS, JOINT_STATE), "the turntable angle") or _only(
        summary, [n for n in summary.of_type(*SCALARS) if named(n, "angle", "turntable")], "the turntable angle", "--angle")
    skeleton = given(opts.skeleton_topic, (JOINT_STATE, *ARRAYS), "the skeleton stream")
    if skeleton is None:
        cands = [n for n in summary.of_type(JOINT_STATE, *ARRAYS) if n != angle and not named(n, "turntable")]
        skeleton = _only(summary, [n for n in cands if named(n, "skeleton")] or cands, "the skeleton stream", "--skeleton")
        if skeleton is None:
            raise BagError(f"{summary.path}: no JointState (or Float64MultiArray) topic for the skeleton stream")
    return {"labels": labels, "scans": scans, "skeleton": skeleton, "angle": angle}


def _image_inputs(b: Bag, summary: BagSummary, opts: ImportOptions, image_topics: Sequence[str],
                  camera: RigCamera) -> tuple[str | None, str | None, Intrinsics | None]:
    """For depth-image scans: (colour topic, CameraInfo topic, intrinsics); all None for point clouds."""
    if not image_topics:
        return None, None, None
    color_topic: str | None
    info_topic: str | None
    if opts.color_topic is not None:
        if summary.topic(opts.color_topic).msgtype != IMAGE:
            raise BagError(f"{opts.color_topic}: is {summary.topic(opts.color_topic).msgtype}; the colour must be an Image")
        color_topic = opts.color_topic
    else:
        color_topic = _only(summary, [n for n in summary.of_type(IMAGE) if n not in image_topics and "depth" not in n.lower()],
                            "the colour image", "--color")
    if opts.info_topic is not None:
        if summary.topic(opts.info_topic).msgtype != CAMERA_INFO:
            raise BagError(f"{opts.info_topic}: is {summary.topic(opts.info_topic).msgtype}, not CameraInfo")
        info_topic = opts.info_topic
    else:
        infos = summary.of_type(CAMERA_INFO)
        near = [n for n in infos if n.rsplit("/", 1)[0] == image_topics[0].rsplit("/", 1)[0]]
        info_topic = _only(summary, near or infos, "the depth camera's CameraInfo", "--camera-info")
    intr = None
    if info_topic is not None:
        intr = next((camera_info_intrinsics(m) for _k, _t, m in b.messages(info_topic)), None)
    elif camera.intrinsics is not None:
        intr = replace(camera.intrinsics, depth_scale=1000.0)  # the folder's depth PNGs are in mm
    if intr is None:
        raise BagError(f"{b.path}: depth images need intrinsics: a CameraInfo topic (--camera-info) or "
                       "camera.intrinsics in the rig file")
    return color_topic, info_topic, intr


def _subsample(items: list[Scan], n: int) -> list[Scan]:
    if n <= 0 or len(items) <= n:
        return items
    idx = np.unique(np.round(np.linspace(0, len(items) - 1, n)).astype(int))
    return [items[i] for i in idx]


def _choose_scans(b: Bag, opts: ImportOptions, selections: list[tuple[str, Selection]], scan_topic: str | None,
                  scan_topics: list[str], objects: list[tuple[str, Selection]], states: list[Selection]) -> list[Scan]:
    """Every scan message's time and frame, which object or state it shows, and the ones kept of each."""
    scans: list[Scan] = []
    for topic in scan_topics:
        for k, t, msg in b.messages(topic):
            ts = (stamp_ns(msg, t, opts.clock) - b.start_ns) / 1e9
            groups = [g for g, sel in selections if (sel.topic or scan_topic) == topic and sel.holds(topic, ts)]
            if len(groups) > 1:
                raise BagError(f"{topic}: the scan at {ts:.3f} s falls in two selections ({', '.join(groups)}); "
                               "windows must not overlap")
            if groups:
                scans.append(Scan(topic, k, ts, frame_id(msg), groups[0]))
    by_group: dict[str, list[Scan]] = {}
    for sc in sorted(scans, key=lambda s: s.t_s):
        by_group.setdefault(sc.group, []).append(sc)
    ids = [oid for oid, _ in objects]
    empty = [g for g in [*(f"object:{o}" for o in ids), *(f"state:{i}" for i in range(1, len(states) + 1))] if g not in by_group]
    if empty:
        g = empty[0]
        sel = dict(objects)[g.split(":", 1)[1]] if g.startswith("object:") else states[int(g.split(":")[1]) - 1]
        raise BagError(f"{b.path}: no scan for {g.replace(':', ' ')} ({sel.describe()}); see the topics and times with --list")
    chosen: list[Scan] = []
    for g, lst in by_group.items():
        models = [s for s in lst if s.frame == opts.turntable_frame]
        if g.startswith("state:") and models:
            chosen.append(models[-1])  # an already fused model: the last one published counts
        elif g.startswith("object:") and models and len(models) == len(lst):
            raise BagError(f"{g.split(':')[1]}: its scans are in the '{opts.turntable_frame}' frame; object views "
                           "must be camera-frame scans (a fused model is accepted for states only)")
        else:
            chosen += _subsample([s for s in lst if s.frame != opts.turntable_frame], opts.max_views)
    return chosen
