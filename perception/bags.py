"""Recorded ROS 1 / ROS 2 bags <-> demonstration folders (CONTRACTS.md §7), with ``rosbags``.

``import_bag`` turns a recording of the PAD rig (Kinect point clouds or depth images on a
turntable, a joint-angle stream of the demonstrator) into the folder ``pad learn`` reads;
``export_bag`` writes a folder back as a bag (to replay it, or to try the importer).

Which scans show which object, and which are the models after each action, the user says:
by an annotation topic (``std_msgs/String`` "object bolt", "state", "none", published while
recording), by time windows (seconds from the bag's start, as ``summarize`` lists them) or by
a topic of its own. Choices and their reasons: ``docs/bags.md``.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from domains.errors import BackendMissing, BagError, CloudError
from domains.files import write_atomic
from perception.clouds import MAX_POINTS, Intrinsics, as_points

FORMAT = "pad.demonstration/1"
IMPORT_FORMAT = "pad.bag-import/1"

POINTCLOUD2 = "sensor_msgs/msg/PointCloud2"
IMAGE = "sensor_msgs/msg/Image"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
JOINT_STATE = "sensor_msgs/msg/JointState"
STRING = "std_msgs/msg/String"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
SCALARS = ("std_msgs/msg/Float64", "std_msgs/msg/Float32")
ARRAYS = ("std_msgs/msg/Float64MultiArray", "std_msgs/msg/Float32MultiArray")

#: Depth encodings read, with the factor from raw values to metres.
DEPTH_ENCODINGS = {"16uc1": ("u2", 1e-3), "mono16": ("u2", 1e-3), "32fc1": ("f4", 1.0)}
#: Colour encodings read, with their channel count and the order that gives RGB.
COLOR_ENCODINGS = {"rgb8": (3, (0, 1, 2)), "bgr8": (3, (2, 1, 0)), "rgba8": (4, (0, 1, 2)),
                   "bgra8": (4, (2, 1, 0)), "mono8": (1, (0, 0, 0))}
_POINT_TYPES = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
#: The paper rig's plate radius (m), used when the rig file does not give one.
DEFAULT_RADIUS_M = 0.16
#: A colour frame farther than this (s) from a depth frame is not paired with it.
COLOR_PAIR_S = 0.1
#: Export: seconds between two scans, and the epoch of the first message (2023-11-14).
EXPORT_GAP_S = 1.0
EXPORT_START_NS = 1_700_000_000 * 10**9


def _rosbags() -> Any:
    try:
        import rosbags.highlevel  # noqa: F401
        import rosbags.typesys
    except ImportError:  # pragma: no cover - a dependency of PAD
        raise BackendMissing("reading bags needs rosbags: pip install rosbags") from None
    return rosbags


# ------------------------------------------------------------------------------ summary


@dataclass(frozen=True)
class TopicSummary:
    """One topic: name, message type (``sensor_msgs/msg/Image``), messages, first/last bag time (s from start)."""

    name: str
    msgtype: str
    count: int
    start_s: float
    end_s: float


@dataclass(frozen=True)
class BagSummary:
    """A bag: path, ROS version (1 or 2), start (ns since the epoch), duration (s), topics by name."""

    path: Path
    ros: int
    start_ns: int
    duration_s: float
    topics: tuple[TopicSummary, ...]

    def topic(self, name: str) -> TopicSummary:
        """The topic called ``name``; BagError listing the topics otherwise."""
        for t in self.topics:
            if t.name == name:
                return t
        raise BagError(f"{self.path}: no topic '{name}'; topics: {', '.join(t.name for t in self.topics) or 'none'}")

    def of_type(self, *msgtypes: str) -> list[str]:
        """Names of the topics of any of these message types."""
        return [t.name for t in self.topics if t.msgtype in msgtypes]


class _Bag:
    """An open bag (or split ROS 1 recording): AnyReader, its start, message iteration with decode errors mapped."""

    def __init__(self, paths: Sequence[Path]) -> None:
        _rosbags()
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        if not paths:
            raise BagError("no bag given")
        path = paths[0] if len(paths) == 1 else Path("+".join(p.name for p in paths))
        self.path = path
        for p in paths:
            if not p.exists():
                raise BagError(f"{p}: no such bag (a ROS 1 .bag file or a ROS 2 bag folder)")
        if len(paths) > 1 and any(p.suffix != ".bag" for p in paths):
            raise BagError("several bags are read together only as ROS 1 .bag files (a split recording); "
                           "a ROS 2 bag is one folder")
        try:
            # ROS 2 bags before Iron carry no message definitions: decode them with the standard ones
            self.reader = AnyReader(list(paths), default_typestore=get_typestore(Stores.LATEST))
            self.reader.open()
        except Exception as err:  # rosbags raises several types (reader, storage, yaml, sqlite)
            raise BagError(f"{path}: not a readable ROS bag ({_reason(err)}); expected a ROS 1 .bag file "
                           "or a ROS 2 bag (folder with metadata.yaml, .db3 or .mcap)") from None
        self.ros = 2 if self.reader.is2 else 1
        self.start_ns = int(self.reader.start_time) if self.reader.message_count else 0

    def close(self) -> None:
        self.reader.close()

    def summary(self, *, times: bool = True) -> BagSummary:
        """Topics with types and counts; their first/last times need a pass over the bag (``times``)."""
        r = self.reader
        topics = []
        for name, info in sorted(r.topics.items()):
            conns = [c for c in r.connections if c.topic == name]
            stamps = [t for _c, t, _raw in r.messages(connections=conns)] if conns and times else []
            first = (min(stamps) - self.start_ns) / 1e9 if stamps else 0.0
            last = (max(stamps) - self.start_ns) / 1e9 if stamps else 0.0
            topics.append(TopicSummary(name, str(info.msgtype or "?"), int(info.msgcount), first, last))
        dur = (int(r.end_time) - self.start_ns) / 1e9 if r.message_count else 0.0
        return BagSummary(self.path, self.ros, self.start_ns, dur, tuple(topics))

    def messages(self, topic: str) -> Iterator[tuple[int, int, Any]]:
        """(index on the topic, bag time ns, decoded message) for every message of ``topic``."""
        conns = [c for c in self.reader.connections if c.topic == topic]
        for k, (conn, t, raw) in enumerate(self.reader.messages(connections=conns)):
            try:
                msg = self.reader.deserialize(raw, conn.msgtype)
            except Exception as err:
                raise BagError(f"{self.path}: {topic} message {k} cannot be decoded ({_reason(err)})") from None
            yield k, int(t), msg


def _reason(err: BaseException) -> str:
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0]}" if text else type(err).__name__


BagPath = str | os.PathLike[str] | Sequence[str | os.PathLike[str]]


def _paths(bag: BagPath) -> list[Path]:
    """One bag path, or several ROS 1 files of a split recording."""
    if isinstance(bag, (str, os.PathLike)):
        return [Path(bag)]
    return [Path(p) for p in bag]


def summarize(bag: BagPath) -> BagSummary:
    """Topics of a bag (or of a split ROS 1 recording's files) with types, message counts and time ranges."""
    b = _Bag(_paths(bag))
    try:
        return b.summary()
    finally:
        b.close()


# ------------------------------------------------------------------------------ messages


def _rows(data: Any, height: int, row_step: int, used: int, what: str) -> np.ndarray:
    """The (height, used) bytes of a row-padded buffer."""
    buf = np.ascontiguousarray(np.asarray(data, dtype=np.uint8)).ravel()
    if row_step < used or buf.size < height * row_step:
        raise BagError(f"{what}: data holds {buf.size} bytes, {height} rows of {row_step} (>= {used}) expected")
    return np.ascontiguousarray(buf[: height * row_step].reshape(height, row_step)[:, :used])


def pointcloud2_to_array(msg: Any) -> np.ndarray:
    """A sensor_msgs/PointCloud2 -> cloud array (CONTRACTS.md §6), NaN kept where depth is missing.

    Organised clouds (height > 1) give (H,W,3|6), others (N,3|6); colour from a packed ``rgb`` /
    ``rgba`` field (float32 or uint32, PCL's 0x00RRGGBB) or from ``r g b`` fields, in [0, 1].
    """
    h, w, step = int(msg.height), int(msg.width), int(msg.point_step)
    if h * w > MAX_POINTS:
        raise CloudError(f"PointCloud2 of {h * w} points; clouds over {MAX_POINTS} points are refused")
    fields = {str(f.name): f for f in msg.fields}
    missing = [c for c in "xyz" if c not in fields]
    if missing:
        raise BagError(f"PointCloud2 lacks field(s) {', '.join(missing)}; has {', '.join(fields) or 'none'}")
    order = ">" if msg.is_bigendian else "<"
    colour = next((n for n in ("rgb", "rgba") if n in fields), None)
    wanted = ["x", "y", "z"]
    if colour is not None:
        wanted.append(colour)
    elif all(n in fields for n in "rgb"):
        wanted += ["r", "g", "b"]  # separate channels (0..255 or 0..1)
    formats = []
    for n in wanted:
        code = _POINT_TYPES.get(int(fields[n].datatype))
        if code is None:
            raise BagError(f"PointCloud2 field '{n}' has unknown datatype {fields[n].datatype}")
        formats.append(order + code)
    dtype = np.dtype({"names": wanted, "formats": formats, "offsets": [int(fields[n].offset) for n in wanted],
                      "itemsize": step})
    if dtype.itemsize != step or any(int(fields[n].offset) + np.dtype(f).itemsize > step for n, f in zip(wanted, formats, strict=True)):
        raise BagError(f"PointCloud2 fields do not fit its point_step of {step} bytes")
    rec = _rows(msg.data, h, int(msg.row_step), w * step, "PointCloud2").view(dtype).reshape(h, w)
    xyz = np.stack([rec[c].astype(np.float64) for c in "xyz"], axis=-1)
    parts = [xyz]
    if colour is not None:
        raw = rec[colour]
        packed = raw.astype(np.float32).view(np.uint32) if raw.dtype.kind == "f" and raw.dtype.itemsize == 4 else raw.astype(np.uint32)
        parts.append(np.stack([(packed >> s) & 0xFF for s in (16, 8, 0)], axis=-1).astype(np.float64) / 255.0)
    elif len(wanted) == 6:
        rgb = np.stack([rec[c].astype(np.float64) for c in "rgb"], axis=-1)
        parts.append(rgb / 255.0 if rgb.max(initial=0.0) > 1.0 else rgb)
    cloud = np.concatenate(parts, axis=-1)
    return cloud if h > 1 else cloud.reshape(h * w, -1)


def _image(msg: Any, itemsize: int, channels: int, code: str) -> np.ndarray:
    h, w = int(msg.height), int(msg.width)
    if h * w > MAX_POINTS:
        raise CloudError(f"image of {h * w} pixels; more than {MAX_POINTS} are refused")
    rows = _rows(msg.data, h, int(msg.step), w * itemsize * channels, f"Image ({msg.encoding})")
    order = ">" if msg.is_bigendian else "<"
    return rows.view(order + code if itemsize > 1 else code).reshape(h, w, channels)


def depth_image_to_metres(msg: Any) -> np.ndarray:
    """A depth sensor_msgs/Image (16UC1/mono16 in mm, 32FC1 in m) -> (H,W) metres, NaN = missing."""
    enc = str(msg.encoding).lower()
    if enc not in DEPTH_ENCODINGS:
        raise BagError(f"depth image encoding '{msg.encoding}' is not supported; known: 16UC1, mono16, 32FC1")
    code, scale = DEPTH_ENCODINGS[enc]
    raw = _image(msg, np.dtype(code).itemsize, 1, code)[..., 0].astype(np.float64) * scale
    return np.where(np.isfinite(raw) & (raw > 0), raw, np.nan)


def color_image_to_rgb(msg: Any) -> np.ndarray:
    """A colour sensor_msgs/Image (rgb8, bgr8, rgba8, bgra8, mono8) -> (H,W,3) uint8 RGB."""
    enc = str(msg.encoding).lower()
    if enc not in COLOR_ENCODINGS:
        raise BagError(f"colour image encoding '{msg.encoding}' is not supported; known: {', '.join(COLOR_ENCODINGS)}")
    channels, order = COLOR_ENCODINGS[enc]
    img = _image(msg, 1, channels, "u1")
    return np.ascontiguousarray(img[..., list(order)])


def camera_info_intrinsics(msg: Any, depth_scale: float = 1000.0) -> Intrinsics:
    """sensor_msgs/CameraInfo -> Intrinsics (K's fx fy cx cy, the image size; depth PNGs in mm)."""
    K = np.asarray(getattr(msg, "k", None) if hasattr(msg, "k") else getattr(msg, "K", None), dtype=float).ravel()
    if K.size != 9 or K[0] <= 0 or K[4] <= 0 or int(msg.width) <= 0 or int(msg.height) <= 0:
        raise BagError("CameraInfo has no usable intrinsics (K all zero or no image size): the camera is not calibrated")
    return Intrinsics(fx=float(K[0]), fy=float(K[4]), cx=float(K[2]), cy=float(K[5]),
                      width=int(msg.width), height=int(msg.height), depth_scale=depth_scale)


def _stamp_ns(msg: Any, bag_ns: int, clock: str) -> int:
    """The header stamp (ns) when asked for and set, the bag's receive time otherwise."""
    if clock == "header":
        stamp = getattr(getattr(msg, "header", None), "stamp", None)
        if stamp is not None:
            ns = int(stamp.sec) * 10**9 + int(getattr(stamp, "nanosec", getattr(stamp, "nsec", 0)))
            if ns > 0:
                return ns
    return bag_ns


def _frame_id(msg: Any) -> str:
    return str(getattr(getattr(msg, "header", None), "frame_id", "") or "").lstrip("/")


def _quat_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    q = np.array([w, x, y, z], dtype=float)
    n = float(np.linalg.norm(q))
    if n < 1e-9:
        raise BagError("a transform has a zero rotation quaternion")
    w, x, y, z = q / n
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _static_tf(b: _Bag, parent: str, child: str) -> np.ndarray:
    """T_parent_child (maps child coordinates into parent's) chained over the bag's /tf_static."""
    topics = [n for n in b.summary(times=False).of_type(TF_MESSAGE) if n.rstrip("/").endswith("tf_static")]
    if not topics:
        raise BagError(f"{b.path}: no /tf_static topic (tf2_msgs/TFMessage) to take the {parent} -> {child} transform from")
    edges: dict[str, dict[str, np.ndarray]] = {}
    for topic in topics:
        for _k, _t, msg in b.messages(topic):
            for ts in msg.transforms:
                p, c = str(ts.header.frame_id).lstrip("/"), str(ts.child_frame_id).lstrip("/")
                tr, rot = ts.transform.translation, ts.transform.rotation
                T = np.eye(4)
                T[:3, :3] = _quat_matrix(float(rot.x), float(rot.y), float(rot.z), float(rot.w))
                T[:3, 3] = [float(tr.x), float(tr.y), float(tr.z)]
                edges.setdefault(p, {})[c] = T
                edges.setdefault(c, {})[p] = np.linalg.inv(T)
    want_p, want_c = parent.lstrip("/"), child.lstrip("/")
    seen = {want_p: np.eye(4)}
    queue = [want_p]
    while queue:  # breadth first over the tf tree, either direction
        f = queue.pop(0)
        for g, T in edges.get(f, {}).items():
            if g not in seen:
                seen[g] = seen[f] @ T
                queue.append(g)
    if want_c not in seen:
        raise BagError(f"{b.path}: /tf_static does not connect '{want_p}' to '{want_c}'; frames: {', '.join(sorted(edges)) or 'none'}")
    return seen[want_c]


def static_transform(bag: BagPath, parent: str, child: str) -> np.ndarray:
    """The 4x4 pose of frame ``child`` in frame ``parent`` from a bag's ``/tf_static`` (metres)."""
    b = _Bag(_paths(bag))
    try:
        return _static_tf(b, parent, child)
    finally:
        b.close()


# ------------------------------------------------------------------------------ selections


@dataclass(frozen=True)
class Selection:
    """Which scans: a topic (None = the scan topic) and a time window (s from the bag's start)."""

    topic: str | None = None
    start_s: float = -math.inf
    end_s: float = math.inf

    def holds(self, topic: str, t_s: float) -> bool:
        return (self.topic is None or self.topic == topic) and self.start_s <= t_s < self.end_s

    def describe(self) -> str:
        win = "" if (self.start_s, self.end_s) == (-math.inf, math.inf) else f"{_num(self.start_s)}:{_num(self.end_s)}"
        return "@".join(p for p in (self.topic or "", win) if p) or "all"


def _num(x: float) -> str:
    return "" if math.isinf(x) else f"{x:g}"


_WINDOW = re.compile(r"^\s*([-+0-9.eE]*)\s*:\s*([-+0-9.eE]*)\s*$")


def parse_selection(text: str) -> Selection:
    """``START:END`` (s from the bag start; either may be empty), ``/topic`` or ``/topic@START:END``."""
    s = text.strip()
    topic: str | None = None
    if s.startswith("/"):
        topic, _, s = s.partition("@")
        if not s:
            return Selection(topic)
    m = _WINDOW.match(s)
    if not m:
        raise BagError(f"'{text}': expected START:END in seconds from the bag's start, /topic or /topic@START:END")
    try:
        a = float(m.group(1)) if m.group(1) else -math.inf
        b = float(m.group(2)) if m.group(2) else math.inf
    except ValueError:
        raise BagError(f"'{text}': START and END must be numbers of seconds") from None
    if not a < b:
        raise BagError(f"'{text}': the window must end after it starts")
    return Selection(topic, a, b)


def parse_object(text: str) -> tuple[str, Selection]:
    """``ID=SELECTION`` (``bolt=12:30``, ``bolt=/scans/bolt``)."""
    oid, sep, rest = text.partition("=")
    if not sep or not oid.strip() or not rest.strip():
        raise BagError(f"'{text}': expected ID=START:END or ID=/topic (e.g. bolt=12.5:40)")
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", oid.strip()):
        raise BagError(f"'{oid}': an object id is letters, digits, '-', '_' or '.'")
    return oid.strip(), parse_selection(rest)


# ------------------------------------------------------------------------------ import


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


def _matrix(value: Any, what: str) -> np.ndarray:
    try:
        T = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise BagError(f"{what} must be a 4x4 matrix of numbers") from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise BagError(f"{what} must be a finite 4x4 matrix")
    return T


def read_rig(path: str | os.PathLike[str], *, need_transform: bool = True) -> dict[str, Any]:
    """A rig calibration JSON (``camera.T_cam_turntable`` unless taken from tf); BagError if unusable."""
    p = Path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise BagError(f"{p}: no such rig file") from None
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as err:
        raise BagError(f"{p}: not a readable JSON rig file ({err})") from None
    if not isinstance(data, dict) or (data.get("camera") is not None and not isinstance(data["camera"], dict)):
        raise BagError(f"{p}: a rig file is a JSON object with a camera object (camera.T_cam_turntable, 4x4)")
    cam = data.get("camera") or {}
    if "T_cam_turntable" in cam:
        _matrix(cam["T_cam_turntable"], f"{p}: camera.T_cam_turntable")
    elif need_transform:
        raise BagError(f"{p}: a rig file needs camera.T_cam_turntable (4x4, the turntable frame in the camera frame)")
    return data


def _labels(bag: _Bag, topic: str, clock: str) -> tuple[list[tuple[str, Selection]], list[Selection]]:
    """Windows from an annotation topic: 'object ID' and 'state [i]' open one, 'none' closes it."""
    marks = []
    for k, t, msg in bag.messages(topic):
        marks.append(((_stamp_ns(msg, t, clock) - bag.start_ns) / 1e9, str(getattr(msg, "data", "")).split(), k))
    marks.sort(key=lambda m: m[0])
    objects: list[tuple[str, Selection]] = []
    states: dict[int, Selection] = {}
    for i, (t0, words, k) in enumerate(marks):
        t1 = marks[i + 1][0] if i + 1 < len(marks) else math.inf
        word = words[0].lower() if words else "none"
        if word in ("none", "end", "stop", "skeleton", "demonstration"):
            continue
        if word == "object" and len(words) == 2:
            oid, _ = parse_object(f"{words[1]}=0:1")  # checks the id
            objects.append((oid, Selection(None, t0, t1)))
        elif word == "state" and (len(words) == 1 or (len(words) == 2 and words[1].isdigit())):
            n = int(words[1]) if len(words) == 2 else max(states, default=0) + 1
            states[n] = Selection(None, t0, t1)
        else:
            raise BagError(f"{topic} message {k}: '{' '.join(words)}' is not an annotation; "
                           "use 'object ID', 'state [i]' or 'none'")
    if states and sorted(states) != list(range(1, len(states) + 1)):
        raise BagError(f"{topic}: states are numbered {sorted(states)}; expected 1..{len(states)}")
    return objects, [states[i] for i in sorted(states)]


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


def _prepare_out(out: Path) -> bool:
    """True when ``out`` is a previous import to replace; refuses anything else that holds files."""
    if not out.exists():
        return False
    if not out.is_dir():
        raise BagError(f"{out}: exists and is not a folder; choose another --out")
    if not any(out.iterdir()):
        return False
    try:
        meta = json.loads((out / "meta.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        meta = None
    if isinstance(meta, dict) and isinstance(meta.get("imported"), dict) and meta["imported"].get("format") == IMPORT_FORMAT:
        return True
    raise BagError(f"{out}: exists, is not empty and was not written by pad import-bag; choose another --out")


def _dict(value: Any) -> dict[str, Any]:
    return dict(value) if isinstance(value, Mapping) else {}


def _subsample(items: list[Any], n: int) -> list[Any]:
    if n <= 0 or len(items) <= n:
        return items
    idx = np.unique(np.round(np.linspace(0, len(items) - 1, n)).astype(int))
    return [items[i] for i in idx]


@dataclass
class _Scan:
    topic: str
    index: int
    t_s: float
    frame: str
    group: str  # "object:<id>" or "state:<i>"


def import_bag(bag: BagPath, out: str | os.PathLike[str], options: ImportOptions,
               progress: Callable[[str], None] | None = None) -> ImportResult:
    """Convert a recording into a demonstration folder at ``out`` (CONTRACTS.md §7).

    ``out`` must be absent, empty, or a previous import (replaced as a whole). The folder is
    built in a hidden sibling and renamed into place, so an interrupted import leaves nothing.
    """
    say = progress or (lambda _m: None)
    opts = options
    if opts.clock not in ("header", "bag"):
        raise BagError(f"unknown clock '{opts.clock}'; known: header, bag")
    cam = _dict(opts.rig.get("camera"))
    if "T_cam_turntable" not in cam and opts.tf_frames is None:
        raise BagError("the rig calibration needs camera.T_cam_turntable (give --rig FILE.json, or --tf CAMERA:TURNTABLE)")
    T_cam_tt = _matrix(cam["T_cam_turntable"], "camera.T_cam_turntable") if "T_cam_turntable" in cam else np.eye(4)
    tt_meta = _dict(opts.rig.get("turntable"))
    radius = float(opts.radius_m if opts.radius_m is not None else tt_meta.get("radius_m", DEFAULT_RADIUS_M))
    target = Path(out)
    replace = _prepare_out(target)
    paths = _paths(bag)
    b = _Bag(paths)
    notes: list[str] = []
    try:
        if opts.tf_frames is not None:
            T_cam_tt = _static_tf(b, *opts.tf_frames)
            cam = {**cam, "T_cam_turntable": T_cam_tt.tolist(), "tf_frames": list(opts.tf_frames)}
        summary = b.summary(times=False)
        objects, states = list(opts.objects), list(opts.states)
        needs_default = not (objects or states) or any(s.topic is None for _, s in objects) or any(s.topic is None for s in states)
        topics_used: dict[str, str | None] = _resolve_topics(summary, opts, needs_default)
        label_topic, scan_topic = topics_used["labels"], topics_used["scans"]
        skel_topic, angle_topic = str(topics_used["skeleton"]), topics_used["angle"]
        if label_topic is not None and (opts.label_topic is not None or not (objects or states)):
            lab_obj, lab_states = _labels(b, label_topic, opts.clock)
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
        selections = [(f"object:{oid}", sel) for oid, sel in objects] + [(f"state:{i}", sel) for i, sel in enumerate(states, 1)]
        for _g, sel in selections:
            if sel.topic is not None:
                info = summary.topic(sel.topic)
                if info.msgtype not in (POINTCLOUD2, IMAGE):
                    raise BagError(f"{sel.topic}: is {info.msgtype}; scans must be PointCloud2 or a depth Image")
        scan_topics = sorted({name for _g, sel in selections if (name := sel.topic or scan_topic) is not None})
        image_topics = [t for t in scan_topics if summary.topic(t).msgtype == IMAGE]
        color_topic = info_topic = None
        intr = None
        if image_topics:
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
            if info_topic is not None:
                intr = next((camera_info_intrinsics(m) for _k, _t, m in b.messages(info_topic)), None)
            elif isinstance(cam.get("intrinsics"), dict):
                intr = Intrinsics.from_dict({**cam["intrinsics"], "depth_scale": 1000.0})
            if intr is None:
                raise BagError(f"{b.path}: depth images need intrinsics: a CameraInfo topic (--camera-info) or "
                               "camera.intrinsics in the rig file")
        topics_used.update({"color": color_topic, "camera_info": info_topic})

        # every scan message's time and frame, then which object or state it shows
        say("reading scan times")
        scans: list[_Scan] = []
        for topic in scan_topics:
            for k, t, msg in b.messages(topic):
                ts = (_stamp_ns(msg, t, opts.clock) - b.start_ns) / 1e9
                groups = [g for g, sel in selections if (sel.topic or scan_topic) == topic and sel.holds(topic, ts)]
                if len(groups) > 1:
                    raise BagError(f"{topic}: the scan at {ts:.3f} s falls in two selections ({', '.join(groups)}); "
                                   "windows must not overlap")
                if groups:
                    scans.append(_Scan(topic, k, ts, _frame_id(msg), groups[0]))
        by_group: dict[str, list[_Scan]] = {}
        for sc in sorted(scans, key=lambda s: s.t_s):
            by_group.setdefault(sc.group, []).append(sc)
        empty = [g for g in [*(f"object:{o}" for o in ids), *(f"state:{i}" for i in range(1, len(states) + 1))] if g not in by_group]
        if empty:
            g = empty[0]
            sel = dict(objects)[g.split(":", 1)[1]] if g.startswith("object:") else states[int(g.split(":")[1]) - 1]
            raise BagError(f"{b.path}: no scan for {g.replace(':', ' ')} ({sel.describe()}); see the topics and times with --list")
        chosen: list[_Scan] = []
        for g, lst in by_group.items():
            models = [s for s in lst if s.frame == opts.turntable_frame]
            if g.startswith("state:") and models:
                chosen.append(models[-1])  # an already fused model: the last one published counts
            elif g.startswith("object:") and models and len(models) == len(lst):
                raise BagError(f"{g.split(':')[1]}: its scans are in the '{opts.turntable_frame}' frame; object views "
                               "must be camera-frame scans (a fused model is accepted for states only)")
            else:
                chosen += _subsample([s for s in lst if s.frame != opts.turntable_frame], opts.max_views)
        angles = _angle_track(b, angle_topic, opts.clock) if angle_topic else None

        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=target.parent))
        try:
            views_meta, states_meta = _write_scans(b, tmp, chosen, angles, image_topics, color_topic, intr,
                                                   T_cam_tt, radius, opts, notes, say)
            say("skeleton")
            stream = _skeleton(b, skel_topic, opts.joints, opts.clock, notes)
            from perception.skeleton import write_skeleton

            write_skeleton(tmp / "skeleton.npz", stream)
            kept = [o for o in ids if views_meta.get(o)]
            notes += [f"object {o}: no scan kept a point on the turntable; left out" for o in ids if o not in kept]
            if len(kept) < 2:
                raise BagError(f"{b.path}: only {len(kept)} object(s) kept points on the turntable "
                               f"({', '.join(kept) or 'none'}); check the rig calibration or use --no-extract")
            camera_meta = {k: v for k, v in cam.items() if k != "intrinsics"}
            if intr is not None:
                camera_meta["intrinsics"] = intr.to_dict()
            elif "intrinsics" in cam:
                camera_meta["intrinsics"] = cam["intrinsics"]
            placements = _dict(opts.rig.get("placements"))
            meta = {
                "format": FORMAT,
                "simulated": False,
                "rate_hz": round(stream.rate_hz, 6),
                "camera": camera_meta,
                "turntable": {**tt_meta, "radius_m": radius},
                "skeleton": {"file": "skeleton.npz", "rate_hz": round(stream.rate_hz, 6), "channels": list(stream.names),
                             "topic": skel_topic},
                "views": {o: views_meta[o] for o in kept},
                **({"placements": {o: placements[o] for o in kept if o in placements}} if placements else {}),
                "states": states_meta,
                "imported": {
                    "format": IMPORT_FORMAT, "bag": str(paths[0].resolve()) if len(paths) == 1 else [str(p.resolve()) for p in paths], "ros": b.ros,
                    "start_ns": b.start_ns, "clock": opts.clock, "topics": topics_used,
                    "objects": {o: s.describe() for o, s in objects}, "states": [s.describe() for s in states],
                    "extract": opts.extract, "max_views": opts.max_views, "notes": notes,
                },
            }
            write_atomic(tmp / "meta.json", json.dumps(meta, indent=1) + "\n")
            _swap_into_place(tmp, target, replace)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    finally:
        b.close()
    return ImportResult(target, b.path, {o: len(views_meta[o]) for o in kept}, len(states_meta), len(stream),
                        stream.names, topics_used, tuple(notes))


def _swap_into_place(tmp: Path, target: Path, replace: bool) -> None:
    if target.exists() and not replace:
        target.rmdir()  # empty (checked before): replaced by the finished folder in one rename
        os.replace(tmp, target)
        return
    if not target.exists():
        os.replace(tmp, target)
        return
    old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old.", dir=target.parent))
    os.replace(target, old / "x")
    os.replace(tmp, target)
    shutil.rmtree(old, ignore_errors=True)


def _angle_track(bag: _Bag, topic: str, clock: str) -> tuple[np.ndarray, np.ndarray]:
    """(times s, unwrapped angles rad) of the turntable angle topic."""
    ts, vals = [], []
    for _k, t, msg in bag.messages(topic):
        if hasattr(msg, "position"):
            if len(msg.position) == 0:
                continue
            v = float(msg.position[0])
        else:
            v = float(msg.data)
        ts.append((_stamp_ns(msg, t, clock) - bag.start_ns) / 1e9)
        vals.append(v)
    if not ts:
        raise BagError(f"{topic}: no turntable angle in the topic")
    order = np.argsort(ts, kind="stable")
    return np.asarray(ts)[order], np.unwrap(np.asarray(vals)[order])


def _angle_at(track: tuple[np.ndarray, np.ndarray] | None, t_s: float, k: int, n: int) -> float:
    if track is None:
        return 2.0 * math.pi * k / n  # equally spaced over one turn (docs/bags.md)
    return float(np.mod(np.interp(t_s, track[0], track[1]), 2.0 * math.pi))


def _write_scans(
    b: _Bag, tmp: Path, chosen: list[_Scan],
    angles: tuple[np.ndarray, np.ndarray] | None, image_topics: Sequence[str], color_topic: str | None,
    intr: Intrinsics | None, T_cam_tt: np.ndarray, radius: float, opts: ImportOptions, notes: list[str],
    say: Callable[[str], None],
) -> tuple[dict[str, list[dict[str, Any]]], list[dict[str, Any]]]:
    """Decode the chosen scans, extract, write views and state models -> (meta views, meta states)."""
    from perception.extraction import Plane, extract_objects
    from perception.io import write_cloud, write_depth_folder
    from perception.modelling import fuse_views

    colour_frames = _colour_for(b, color_topic, [s for s in chosen if s.topic in image_topics], opts.clock) if color_topic else {}
    plane = Plane.from_pose(T_cam_tt)
    want = {(s.topic, s.index): s for s in chosen}
    groups: dict[str, list[tuple[_Scan, np.ndarray]]] = {}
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
            if sc.frame == opts.turntable_frame:
                pts = _finite(cloud)
            else:
                pts = _extract(cloud, plane, T_cam_tt, radius, extract_objects) if opts.extract else _finite(cloud)
            groups.setdefault(sc.group, []).append((sc, pts))
    views_meta: dict[str, list[dict[str, Any]]] = {}
    states_meta: list[dict[str, Any]] = []
    for g in sorted(groups, key=lambda g: (g.startswith("state:"), int(g.split(":")[1]) if g.startswith("state:") else 0, g)):
        entries = sorted(groups[g], key=lambda e: e[0].t_s)
        kind, name = g.split(":", 1)
        say(f"{kind} {name}: {len(entries)} scan(s)")
        views: list[np.ndarray] = []
        view_angles: list[float] = []
        info: list[dict[str, Any]] = []
        model = None
        n_views = sum(1 for e in entries if e[0].frame != opts.turntable_frame)
        k = -1
        for sc, pts in entries:
            if sc.frame == opts.turntable_frame:
                model = pts
                info.append({"topic": sc.topic, "t_s": round(sc.t_s, 9), "frame": "turntable"})
                continue
            k += 1  # the scan's place in the window, counted before empty views are dropped
            if len(pts) == 0:
                notes.append(f"{kind} {name}: the scan at {sc.t_s:.3f} s has no point on the turntable; skipped")
                continue
            a = _angle_at(angles, sc.t_s, k, n_views)
            views.append(pts)
            view_angles.append(a)
            info.append({"topic": sc.topic, "t_s": round(sc.t_s, 9), "angle_rad": a, "frame": "camera"})
        if kind == "object":
            lst = []
            for k, (pts, inf) in enumerate(zip(views, info, strict=True)):
                rel = f"turntable/{name}/view_{k:02d}.ply"
                write_cloud(tmp / rel, pts)
                lst.append({"file": rel, **inf})
            views_meta[name] = lst
        else:
            i = int(name)
            if model is None:
                if not views:
                    raise BagError(f"state {i}: no scan kept a point on the turntable")
                model = fuse_views(views, view_angles, T_cam_tt)
            rel = f"states/step_{i}.ply"
            write_cloud(tmp / rel, model)
            states_meta.append({"step": i, "file": rel, "frame": "turntable", "views": len(views),
                                "angles_rad": view_angles, "scans": info})
    return views_meta, states_meta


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


def _colour_for(b: _Bag, topic: str, scans: Sequence[_Scan], clock: str) -> dict[tuple[str, int], np.ndarray]:
    """The colour frame nearest in time to each depth scan (within COLOR_PAIR_S)."""
    times = [((_stamp_ns(m, t, clock) - b.start_ns) / 1e9, k) for k, t, m in b.messages(topic)]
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


def _skeleton(b: _Bag, topic: str, joints: tuple[str, ...] | None, clock: str, notes: list[str]) -> Any:
    """The skeleton stream from JointState (by name) or Float*MultiArray (by position) messages."""
    from perception.skeleton import PAPER_CHANNELS, SkeletonError, SkeletonStream

    times: list[float] = []
    rows: list[np.ndarray] = []
    names: tuple[str, ...] | None = joints
    skipped = 0
    for k, t, msg in b.messages(topic):
        if hasattr(msg, "position"):
            have = [str(n) for n in msg.name]
            pos = np.asarray(msg.position, dtype=float)
            if len(pos) != len(have):
                skipped += 1
                continue
            if names is None:
                names = PAPER_CHANNELS if all(c in have for c in PAPER_CHANNELS) else tuple(have)
                if not names:
                    raise BagError(f"{topic} message {k}: a JointState without joint names; give --joints")
            idx = {n: i for i, n in enumerate(have)}
            if any(n not in idx for n in names):
                skipped += 1
                continue
            rows.append(pos[[idx[n] for n in names]])
        else:
            data = np.asarray(msg.data, dtype=float)
            if names is None:
                raise BagError(f"{topic}: a multi-array stream has no joint names; give --joints")
            if data.size != len(names):
                raise BagError(f"{topic} message {k}: {data.size} values for {len(names)} joints ({', '.join(names)})")
            rows.append(data)
        times.append((_stamp_ns(msg, t, clock) - b.start_ns) / 1e9)
    if not rows or names is None:
        wanted = f" with joints {', '.join(joints)}" if joints else ""
        raise BagError(f"{topic}: no skeleton sample{wanted} ({skipped} message(s) lacked a joint)")
    if skipped:
        notes.append(f"{topic}: {skipped} message(s) without every joint of {', '.join(names)} were skipped")
    order = np.argsort(np.asarray(times), kind="stable")
    ts, a = np.asarray(times)[order], np.vstack(rows)[order]
    keep = np.concatenate([np.diff(ts) > 0, [True]])  # of equal stamps the last sample wins
    if not keep.all():
        notes.append(f"{topic}: {int((~keep).sum())} sample(s) with a repeated time stamp dropped")
    try:
        return SkeletonStream(ts[keep], a[keep], names)
    except SkeletonError as err:
        raise BagError(f"{topic}: {err.message.removeprefix('skeleton stream: ')}") from None


# ------------------------------------------------------------------------------ export


@dataclass(frozen=True)
class ExportResult:
    """The bag written, its ROS version, and its topics with message counts."""

    path: Path
    ros: int
    topics: Mapping[str, int]


#: Topics ``export_bag`` writes (and ``import_bag`` then finds by type without options).
EXPORT_TOPICS = {"scans": "/camera/depth_registered/points", "angle": "/turntable/angle",
                 "skeleton": "/skeleton/joint_states", "labels": "/pad/label", "tf_static": "/tf_static"}
EXPORT_CAMERA_FRAME = "camera_rgb_optical_frame"


def export_bag(demo: str | os.PathLike[str], bag: str | os.PathLike[str], *, ros: int | None = None,
               storage: str = "sqlite3") -> ExportResult:
    """Write a demonstration folder as a bag: ROS 1 for a ``.bag`` path, else a ROS 2 folder.

    Object views go on the scan topic (camera frame) with the turntable angle beside each, one
    object after another announced on the annotation topic; then the skeleton (JointState);
    then each state model (turntable frame). ``import_bag`` with the folder's ``meta.json`` as
    the rig reads it back.
    """
    _rosbags()
    from rosbags.typesys import Stores, get_typestore

    from perception.io import read_cloud
    from perception.skeleton import read_skeleton

    src, dst = Path(demo), Path(bag)
    version = ros if ros is not None else (1 if dst.suffix == ".bag" else 2)
    if version not in (1, 2):
        raise BagError(f"unknown ROS version {version}; known: 1, 2")
    if version == 1 and dst.suffix != ".bag":
        raise BagError(f"{dst}: a ROS 1 bag is a .bag file")
    if version == 2 and dst.suffix == ".bag":
        raise BagError(f"{dst}: a ROS 2 bag is a folder; drop the .bag suffix or use --ros 1")
    if storage not in ("sqlite3", "mcap"):
        raise BagError(f"unknown storage '{storage}'; known: sqlite3, mcap")
    if dst.exists():
        raise BagError(f"{dst}: exists; a bag is never overwritten")
    try:
        meta = json.loads((src / "meta.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:
        raise BagError(f"{src}: not a demonstration folder (meta.json: {err})") from None
    views = meta.get("views") if isinstance(meta, dict) else None
    if not isinstance(views, dict) or not views:
        raise BagError(f"{src / 'meta.json'}: no views of turntable objects")
    stream = read_skeleton(src)
    store = get_typestore(Stores.ROS1_NOETIC if version == 1 else Stores.ROS2_HUMBLE)
    if TF_MESSAGE not in store.types:  # rosbags' noetic store lacks tf2_msgs: its one-line definition
        from rosbags.typesys import get_types_from_msg

        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF_MESSAGE))
    msgs: list[tuple[str, str, int, Any]] = []  # topic, type, ns, message
    t = EXPORT_START_NS
    T_cam_tt = meta.get("camera", {}).get("T_cam_turntable") if isinstance(meta.get("camera"), dict) else None
    if T_cam_tt is not None:
        msgs.append((EXPORT_TOPICS["tf_static"], TF_MESSAGE, t, _tf_message(store, version, t, EXPORT_CAMERA_FRAME,
                                                                             "turntable", _matrix(T_cam_tt, "camera.T_cam_turntable"))))
    gap = int(EXPORT_GAP_S * 1e9)
    for oid, entries in views.items():
        msgs.append((EXPORT_TOPICS["labels"], STRING, t, store.types[STRING](data=f"object {oid}")))
        for e in entries:
            t += gap
            cloud = np.asarray(read_cloud(src / str(e["file"])), dtype=float)
            msgs.append((EXPORT_TOPICS["scans"], POINTCLOUD2, t, make_pointcloud2(store, cloud, t, EXPORT_CAMERA_FRAME, version)))
            angle = store.types["std_msgs/msg/Float64"](data=float(e["angle_rad"]))
            msgs.append((EXPORT_TOPICS["angle"], "std_msgs/msg/Float64", t, angle))
        t += gap
    msgs.append((EXPORT_TOPICS["labels"], STRING, t, store.types[STRING](data="none")))
    t0 = t + gap - int(round(float(stream.t[0]) * 1e9))
    for ti, row in zip(stream.t, stream.angles, strict=True):
        ns = t0 + int(round(float(ti) * 1e9))
        js = store.types[JOINT_STATE](header=_header(store, ns, "", version), name=list(stream.names),
                                      position=np.asarray(row, dtype=np.float64), velocity=np.zeros(0), effort=np.zeros(0))
        msgs.append((EXPORT_TOPICS["skeleton"], JOINT_STATE, ns, js))
        t = ns
    for i in range(1, 10_000):
        p = src / "states" / f"step_{i}.ply"
        if not p.is_file():
            break
        t += gap
        msgs.append((EXPORT_TOPICS["labels"], STRING, t, store.types[STRING](data=f"state {i}")))
        t += gap
        model = np.asarray(read_cloud(p), dtype=float)
        msgs.append((EXPORT_TOPICS["scans"], POINTCLOUD2, t, make_pointcloud2(store, model, t, "turntable", version)))
    msgs.append((EXPORT_TOPICS["labels"], STRING, t + gap, store.types[STRING](data="none")))
    msgs.sort(key=lambda m: m[2])
    return _write_bag(dst, version, storage, store, msgs)


def _header(store: Any, ns: int, frame: str, ros: int) -> Any:
    stamp = store.types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)
    Header = store.types["std_msgs/msg/Header"]
    return Header(seq=0, stamp=stamp, frame_id=frame) if ros == 1 else Header(stamp=stamp, frame_id=frame)


def _tf_message(store: Any, ros: int, ns: int, parent: str, child: str, T: np.ndarray) -> Any:
    """A TFMessage with the one transform T_parent_child."""
    from scipy.spatial.transform import Rotation

    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    g = store.types
    tf = g["geometry_msgs/msg/Transform"](
        translation=g["geometry_msgs/msg/Vector3"](x=float(T[0, 3]), y=float(T[1, 3]), z=float(T[2, 3])),
        rotation=g["geometry_msgs/msg/Quaternion"](x=float(x), y=float(y), z=float(z), w=float(w)))
    stamped = g["geometry_msgs/msg/TransformStamped"](header=_header(store, ns, parent, ros), child_frame_id=child, transform=tf)
    return g[TF_MESSAGE](transforms=[stamped])


def make_pointcloud2(store: Any, cloud: np.ndarray, ns: int, frame: str, ros: int) -> Any:
    """An unorganised PointCloud2 (x y z float32, rgb packed in a float32 as PCL does) of an (N,3|6) cloud."""
    xyz, rgb = as_points(cloud)
    n = len(xyz)
    rec = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "<u4")])
    rec["x"], rec["y"], rec["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    if rgb is not None:
        c = np.clip(np.round(rgb * 255.0), 0, 255).astype(np.uint32)
        rec["rgb"] = (c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]
    PF = store.types["sensor_msgs/msg/PointField"]
    fields = [PF(name=c, offset=4 * i, datatype=7, count=1) for i, c in enumerate("xyz")]
    if rgb is not None:
        fields.append(PF(name="rgb", offset=12, datatype=7, count=1))
    return store.types[POINTCLOUD2](
        header=_header(store, ns, frame, ros), height=1, width=n, fields=fields, is_bigendian=False,
        point_step=16, row_step=16 * n, data=np.frombuffer(rec.tobytes(), dtype=np.uint8), is_dense=True)


def _write_bag(dst: Path, ros: int, storage: str, store: Any, msgs: Sequence[tuple[str, str, int, Any]]) -> ExportResult:
    """Write the messages through rosbags' writer into a hidden sibling, then rename it into place."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    scratch = Path(tempfile.mkdtemp(prefix=f".{dst.name}.", dir=dst.parent))
    tmp = scratch / dst.name
    counts: dict[str, int] = {}
    try:
        writer: Any
        if ros == 1:
            from rosbags.rosbag1 import Writer as Writer1

            writer, serialize = Writer1(tmp), store.serialize_ros1
        else:
            from rosbags.rosbag2 import StoragePlugin
            from rosbags.rosbag2 import Writer as Writer2

            plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
            writer, serialize = Writer2(tmp, version=9, storage_plugin=plugin), store.serialize_cdr
        with writer as w:
            conns: dict[str, Any] = {}
            for topic, typ, ns, msg in msgs:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, typ, typestore=store)
                w.write(conns[topic], ns, serialize(msg, typ))
                counts[topic] = counts.get(topic, 0) + 1
        os.replace(tmp, dst)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return ExportResult(dst, ros, counts)
