"""The chosen scans of a bag into a demonstration folder: decode, crop to the turntable, write views, fuse states."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from domains.errors import BagError
from perception.bags.decoders import (
    color_image_to_rgb,
    depth_image_to_metres,
    pointcloud2_to_array,
    stamp_ns,
)
from perception.bags.reader import Bag
from perception.bags.streams import angle_at
from perception.clouds import Intrinsics
from perception.demofolder import ScanRecord, StateModel, View, write_state, write_view

#: A colour frame farther than this (s) from a depth frame is not paired with it.
COLOR_PAIR_S = 0.1


@dataclass
class Scan:
    """One scan message chosen for the folder: where it is in the bag and what it shows."""

    topic: str
    index: int
    t_s: float
    frame: str
    group: str  # "object:<id>" or "state:<i>"


@dataclass(frozen=True)
class ScanInputs:
    """How to turn the chosen scans into clouds: depth topics, colour, intrinsics, calibration, cropping."""

    image_topics: Sequence[str]
    color_topic: str | None
    intrinsics: Intrinsics | None
    T_cam_turntable: np.ndarray
    radius_m: float
    extract: bool
    turntable_frame: str
    clock: str


def write_scans(
    b: Bag, tmp: Path, chosen: list[Scan], angles: tuple[np.ndarray, np.ndarray] | None, inputs: ScanInputs,
    notes: list[str], say: Callable[[str], None],
) -> tuple[dict[str, tuple[View, ...]], list[StateModel]]:
    """Decode the chosen scans, crop them, write the views and state models -> (views per object, states)."""
    groups = _decode(b, tmp, chosen, inputs, notes)
    views_meta: dict[str, tuple[View, ...]] = {}
    states_meta: list[StateModel] = []
    for g in sorted(groups, key=lambda g: (g.startswith("state:"), int(g.split(":")[1]) if g.startswith("state:") else 0, g)):
        entries = sorted(groups[g], key=lambda e: e[0].t_s)
        kind, name = g.split(":", 1)
        say(f"{kind} {name}: {len(entries)} scan(s)")
        views: list[np.ndarray] = []
        view_angles: list[float] = []
        info: list[ScanRecord] = []
        model = None
        n_views = sum(1 for e in entries if e[0].frame != inputs.turntable_frame)
        k = -1
        for sc, pts in entries:
            if sc.frame == inputs.turntable_frame:
                model = pts
                info.append(ScanRecord(sc.topic, round(sc.t_s, 9), "turntable"))
                continue
            k += 1  # the scan's place in the window, counted before empty views are dropped
            if len(pts) == 0:
                notes.append(f"{kind} {name}: the scan at {sc.t_s:.3f} s has no point on the turntable; skipped")
                continue
            a = angle_at(angles, sc.t_s, k, n_views)
            views.append(pts)
            view_angles.append(a)
            info.append(ScanRecord(sc.topic, round(sc.t_s, 9), "camera", a))
        if kind == "object":
            views_meta[name] = tuple(View(write_view(tmp, name, j, pts), a, "camera", rec.topic, rec.t_s)
                                     for j, (pts, a, rec) in enumerate(zip(views, view_angles, info, strict=True)))
        else:
            i = int(name)
            if model is None:
                if not views:
                    raise BagError(f"state {i}: no scan kept a point on the turntable")
                from perception.modelling import fuse_views

                model = fuse_views(views, view_angles, inputs.T_cam_turntable)
            states_meta.append(StateModel(i, write_state(tmp, i, model), "turntable", len(views), tuple(view_angles),
                                          tuple(info)))
    return views_meta, states_meta


def _decode(b: Bag, tmp: Path, chosen: list[Scan], inputs: ScanInputs, notes: list[str]) -> dict[str, list[tuple[Scan, np.ndarray]]]:
    """Every chosen scan as points (cropped unless it is a fused model), by group; depth frames kept under frames/."""
    from perception.extraction import Plane, extract_objects
    from perception.io import write_depth_folder

    image_topics, color_topic, intr = inputs.image_topics, inputs.color_topic, inputs.intrinsics
    colour_frames = _colour_for(b, color_topic, [s for s in chosen if s.topic in image_topics], inputs.clock) if color_topic else {}
    plane = Plane.from_pose(inputs.T_cam_turntable)
    want = {(s.topic, s.index): s for s in chosen}
    groups: dict[str, list[tuple[Scan, np.ndarray]]] = {}
    for topic in sorted({s.topic for s in chosen}):
        for k, _t, msg in b.messages(topic):
            sc = want.get((topic, k))
            if sc is None:
                continue
            if topic in image_topics:
                depth = depth_image_to_metres(msg)
                assert intr is not None
                if depth.shape != (intr.height, intr.width):
                    raise BagError(f"{topic}: depth image is {depth.shape[1]}x{depth.shape[0]}, the intrinsics say "
                                   f"{intr.width}x{intr.height}")
                rgb = colour_frames.get((topic, k))
                if rgb is not None and rgb.shape[:2] != depth.shape:
                    notes.append(f"{color_topic}: colour {rgb.shape[1]}x{rgb.shape[0]} differs from depth; not used")
                    rgb = None
                cloud = _depth_cloud(depth, intr, rgb)
                sc_group = sc.group.replace(":", "_")
                write_depth_folder(tmp / "frames" / sc_group / f"{topic.strip('/').replace('/', '_')}_{k:05d}", depth, intr, rgb)
            else:
                cloud = pointcloud2_to_array(msg)
            # keep only the object's points: whole Kinect frames are 15 MB each as float arrays
            if sc.frame == inputs.turntable_frame or not inputs.extract:
                pts = _finite(cloud)
            else:
                pts = _extract(cloud, plane, inputs.T_cam_turntable, inputs.radius_m, extract_objects)
            groups.setdefault(sc.group, []).append((sc, pts))
    return groups


def _finite(cloud: np.ndarray) -> np.ndarray:
    """(N,3|6) of the points with finite values (none: an empty array, not an error)."""
    flat = np.asarray(cloud, dtype=np.float64).reshape(-1, cloud.shape[-1])
    return flat[np.all(np.isfinite(flat), axis=1)]


def _extract(cloud: np.ndarray, plane: Any, T_cam_tt: np.ndarray, radius: float, extract: Any) -> np.ndarray:
    """Points above the plate as the rig's extraction does (calibrated plane, plate radius)."""
    clusters = extract(cloud, plane=plane, region_center=T_cam_tt[:3, 3], region_radius=radius,
                       min_points=30, max_distance=2.0)
    width = cloud.shape[-1]
    return np.vstack(clusters) if clusters else np.zeros((0, width))


def _depth_cloud(depth: np.ndarray, intr: Intrinsics, rgb: np.ndarray | None) -> np.ndarray:
    from perception.clouds import depth_to_cloud

    return depth_to_cloud(depth, intr, rgb)


def _colour_for(b: Bag, topic: str, scans: Sequence[Scan], clock: str) -> dict[tuple[str, int], np.ndarray]:
    """The colour frame nearest in time to each depth scan (within COLOR_PAIR_S)."""
    times = [((stamp_ns(m, t, clock) - b.start_ns) / 1e9, k) for k, t, m in b.messages(topic)]
    if not times or not scans:
        return {}
    tt = np.asarray([t for t, _ in times])
    need: dict[int, list[tuple[str, int]]] = {}
    for sc in scans:
        j = int(np.argmin(np.abs(tt - sc.t_s)))
        if abs(tt[j] - sc.t_s) <= COLOR_PAIR_S:
            need.setdefault(times[j][1], []).append((sc.topic, sc.index))
    out: dict[tuple[str, int], np.ndarray] = {}
    for k, _t, msg in b.messages(topic):
        if k in need:
            rgb = color_image_to_rgb(msg)
            for key in need[k]:
                out[key] = rgb
    return out
