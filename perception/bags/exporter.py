"""``export_bag``: a demonstration folder as a ROS 1 or ROS 2 bag that ``import_bag`` reads back.

Object views go on the scan topic (camera frame) with the turntable angle beside each, one
object after another announced on the annotation topic; then the skeleton (JointState); then
each state model (turntable frame). The folder's calibration goes on ``/tf_static``.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from domains.errors import BagError
from perception.bags.decoders import JOINT_STATE, POINTCLOUD2, STRING, TF_MESSAGE
from perception.bags.reader import require_rosbags
from perception.clouds import as_points
from perception.demofolder import DemoFolder, read_folder

#: Seconds between two scans, and the epoch of the first message (2023-11-14).
EXPORT_GAP_S = 1.0
EXPORT_START_NS = 1_700_000_000 * 10**9
#: Topics ``export_bag`` writes (and ``import_bag`` then finds by type without options).
EXPORT_TOPICS = {"scans": "/camera/depth_registered/points", "angle": "/turntable/angle",
                 "skeleton": "/skeleton/joint_states", "labels": "/pad/label", "tf_static": "/tf_static"}
EXPORT_CAMERA_FRAME = "camera_rgb_optical_frame"

_Message = tuple[str, str, int, Any]  # topic, type, bag time ns, message


@dataclass(frozen=True)
class ExportResult:
    """The bag written, its ROS version, and its topics with message counts."""

    path: Path
    ros: int
    topics: Mapping[str, int]


def export_bag(demo: str | os.PathLike[str], bag: str | os.PathLike[str], *, ros: int | None = None,
               storage: str = "sqlite3") -> ExportResult:
    """Write a demonstration folder as a bag: ROS 1 for a ``.bag`` path, else a ROS 2 folder.

    ``import_bag`` with the folder's ``meta.json`` as the rig reads it back.
    """
    require_rosbags()
    from rosbags.typesys import Stores, get_typestore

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
    folder = read_folder(src)  # DemoFolderError (exit 2) naming the file and its fault
    store = get_typestore(Stores.ROS1_NOETIC if version == 1 else Stores.ROS2_HUMBLE)
    if TF_MESSAGE not in store.types:  # rosbags' noetic store lacks tf2_msgs: its one-line definition
        from rosbags.typesys import get_types_from_msg

        store.register(get_types_from_msg("geometry_msgs/TransformStamped[] transforms", TF_MESSAGE))
    msgs = _messages(folder, store, version)
    msgs.sort(key=lambda m: m[2])
    return _write_bag(dst, version, storage, store, msgs)


def _messages(folder: DemoFolder, store: Any, version: int) -> list[_Message]:
    """Every message of the bag: calibration, labelled object views with angles, skeleton, states."""
    from perception.io import read_cloud

    stream = folder.load_skeleton()
    src = folder.path
    msgs: list[_Message] = []
    t = EXPORT_START_NS
    msgs.append((EXPORT_TOPICS["tf_static"], TF_MESSAGE, t, _tf_message(store, version, t, EXPORT_CAMERA_FRAME,
                                                                         "turntable", folder.meta.camera.T_cam_turntable)))
    gap = int(EXPORT_GAP_S * 1e9)
    for oid, entries in folder.object_views.items():
        msgs.append((EXPORT_TOPICS["labels"], STRING, t, store.types[STRING](data=f"object {oid}")))
        for e in entries:
            t += gap
            cloud = np.asarray(read_cloud(src / e.file), dtype=float)
            msgs.append((EXPORT_TOPICS["scans"], POINTCLOUD2, t, make_pointcloud2(store, cloud, t, EXPORT_CAMERA_FRAME, version)))
            angle = store.types["std_msgs/msg/Float64"](data=float(e.angle_rad))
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
    for i, p in enumerate(folder.state_files, start=1):
        t += gap
        msgs.append((EXPORT_TOPICS["labels"], STRING, t, store.types[STRING](data=f"state {i}")))
        t += gap
        model = np.asarray(read_cloud(p), dtype=float)
        msgs.append((EXPORT_TOPICS["scans"], POINTCLOUD2, t, make_pointcloud2(store, model, t, "turntable", version)))
    msgs.append((EXPORT_TOPICS["labels"], STRING, t + gap, store.types[STRING](data="none")))
    return msgs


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


def _write_bag(dst: Path, ros: int, storage: str, store: Any, msgs: Sequence[_Message]) -> ExportResult:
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
