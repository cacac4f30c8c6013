"""An open bag (ROS 1, ROS 2, or a split ROS 1 recording) through ``rosbags``: topics, messages, /tf_static."""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from domains.errors import BackendMissing, BagError
from perception.bags.decoders import TF_MESSAGE, quat_matrix

BagPath = str | os.PathLike[str] | Sequence[str | os.PathLike[str]]


def require_rosbags() -> Any:
    """The ``rosbags`` package (BackendMissing, exit 3, if it is not installed)."""
    try:
        import rosbags.highlevel  # noqa: F401
        import rosbags.typesys
    except ImportError:  # pragma: no cover - a dependency of PAD
        raise BackendMissing("reading bags needs rosbags: pip install rosbags") from None
    return rosbags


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


class Bag:
    """An open bag (or split ROS 1 recording): AnyReader, its start, message iteration with decode errors mapped."""

    def __init__(self, paths: Sequence[Path]) -> None:
        require_rosbags()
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
            raise BagError(f"{path}: not a readable ROS bag ({reason(err)}); expected a ROS 1 .bag file "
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
                raise BagError(f"{self.path}: {topic} message {k} cannot be decoded ({reason(err)})") from None
            yield k, int(t), msg


def reason(err: BaseException) -> str:
    """An exception as one short line: its type and the first line of its message."""
    text = str(err).strip().splitlines()
    return f"{type(err).__name__}: {text[0]}" if text else type(err).__name__


def bag_paths(bag: BagPath) -> list[Path]:
    """One bag path, or several ROS 1 files of a split recording."""
    if isinstance(bag, (str, os.PathLike)):
        return [Path(bag)]
    return [Path(p) for p in bag]


def summarize(bag: BagPath) -> BagSummary:
    """Topics of a bag (or of a split ROS 1 recording's files) with types, message counts and time ranges."""
    b = Bag(bag_paths(bag))
    try:
        return b.summary()
    finally:
        b.close()


def static_tf(b: Bag, parent: str, child: str) -> np.ndarray:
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
                T[:3, :3] = quat_matrix(float(rot.x), float(rot.y), float(rot.z), float(rot.w))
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
    b = Bag(bag_paths(bag))
    try:
        return static_tf(b, parent, child)
    finally:
        b.close()
