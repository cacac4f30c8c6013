"""ROS message decoders: PointCloud2, depth and colour Images, CameraInfo, header stamps and frames.

Each takes a message as ``rosbags`` deserialises it (attribute access, either ROS version) and
gives numpy arrays; an encoding, field or size it cannot read is a ``BagError`` naming it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from domains.errors import BagError, CloudError
from perception.clouds import MAX_POINTS, Intrinsics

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


def _rows(data: Any, height: int, row_step: int, used: int, what: str) -> np.ndarray:
    """The (height, used) bytes of a row-padded buffer."""
    buf = np.ascontiguousarray(np.asarray(data, dtype=np.uint8)).ravel()
    if row_step < used or buf.size < height * row_step:
        raise BagError(f"{what}: data holds {buf.size} bytes, {height} rows of {row_step} (>= {used}) expected")
    return np.ascontiguousarray(buf[: height * row_step].reshape(height, row_step)[:, :used])


def pointcloud2_to_array(msg: Any) -> np.ndarray:
    """A sensor_msgs/PointCloud2 -> cloud array (``perception.clouds``), NaN kept where depth is missing.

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


def stamp_ns(msg: Any, bag_ns: int, clock: str) -> int:
    """The header stamp (ns) when asked for and set, the bag's receive time otherwise."""
    if clock == "header":
        stamp = getattr(getattr(msg, "header", None), "stamp", None)
        if stamp is not None:
            ns = int(stamp.sec) * 10**9 + int(getattr(stamp, "nanosec", getattr(stamp, "nsec", 0)))
            if ns > 0:
                return ns
    return bag_ns


def frame_id(msg: Any) -> str:
    """The message's header frame, without a leading '/' ('' without a header)."""
    return str(getattr(getattr(msg, "header", None), "frame_id", "") or "").lstrip("/")


def quat_matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    """The rotation matrix of a geometry_msgs/Quaternion (normalised first)."""
    from domains.se3 import quat_to_matrix

    if float(np.linalg.norm([w, x, y, z])) < 1e-9:
        raise BagError("a transform has a zero rotation quaternion")
    return quat_to_matrix([w, x, y, z])
