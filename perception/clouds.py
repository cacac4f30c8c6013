"""Point clouds in every accepted form reduced to xyz + rgb arrays.

A *cloud* is an open3d ``PointCloud``, an (N,3) array (xyz, metres), an (N,6) array (xyz +
rgb in [0,1]) or an organized (H,W,3)/(H,W,6) array with NaN where depth is missing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, TypeAlias

import numpy as np
import open3d as o3d

from domains.errors import CloudError

#: Clouds larger than this are refused.
MAX_POINTS = 5_000_000
#: Coordinates beyond this (m) are glitches, not measurements (a flipped exponent bit in a
#: binary file): such points are dropped like NaN ones (open3d's voxel grids overflow on them).
MAX_COORD = 1.0e5

Cloud: TypeAlias = "o3d.geometry.PointCloud | np.ndarray"


def _check_size(n: int) -> None:
    if n > MAX_POINTS:
        raise CloudError(f"cloud has {n:,} points; at most {MAX_POINTS:,} are accepted")


def _as_array(cloud: Any) -> tuple[np.ndarray, np.ndarray | None]:
    """Raw (N,3) xyz and (N,3)|None rgb, non-finite points still in."""
    if isinstance(cloud, o3d.geometry.PointCloud):
        _check_size(len(cloud.points))
        xyz = np.asarray(cloud.points, dtype=np.float64)
        rgb = np.asarray(cloud.colors, dtype=np.float64) if cloud.has_colors() else None
        return xyz.reshape(-1, 3), (rgb.reshape(-1, 3) if rgb is not None else None)
    if isinstance(cloud, o3d.t.geometry.PointCloud):
        return _as_array(cloud.to_legacy())
    if not isinstance(cloud, np.ndarray):
        try:
            cloud = np.asarray(cloud)
        except Exception as err:  # ragged lists and the like
            raise CloudError(f"not a point cloud: {type(cloud).__name__} ({err})") from None
    if cloud.dtype == object or not (np.issubdtype(cloud.dtype, np.number) or cloud.dtype == bool):
        raise CloudError(f"not a point cloud: array of dtype {cloud.dtype}")
    if cloud.ndim not in (2, 3) or cloud.shape[-1] not in (3, 6):
        raise CloudError(
            f"a cloud array must be (N,3), (N,6), (H,W,3) or (H,W,6); got shape {tuple(cloud.shape)}"
        )
    n = int(np.prod(cloud.shape[:-1]))
    _check_size(n)
    flat = np.asarray(cloud, dtype=np.float64).reshape(n, cloud.shape[-1])
    rgb = flat[:, 3:6] if cloud.shape[-1] == 6 else None
    return flat[:, :3], rgb


def _normalise_rgb(rgb: np.ndarray) -> np.ndarray:
    # Colours given as 0..255 (common in exported arrays) are scaled to the contract's [0,1].
    if rgb.size and np.nanmax(rgb) > 1.0 + 1e-6:
        rgb = rgb / 255.0
    return np.clip(rgb, 0.0, 1.0)


def as_points(cloud: Cloud) -> tuple[np.ndarray, np.ndarray | None]:
    """Any cloud -> (xyz (N,3) float64 metres, rgb (N,3) in [0,1] or None); NaN/inf points (and
    points farther than MAX_COORD from the origin along an axis) dropped.

    Raises CloudError for empty, all-NaN, malformed or over-size (> 5,000,000 points) input.
    """
    xyz, rgb = _as_array(cloud)
    if xyz.shape[0] == 0:
        raise CloudError("cloud is empty (0 points)")
    with np.errstate(invalid="ignore"):
        keep = (np.abs(xyz) <= MAX_COORD).all(axis=1)  # False for NaN too
    if rgb is not None:
        keep &= np.isfinite(rgb).all(axis=1)
    if not keep.any():
        raise CloudError(
            f"cloud has no finite points ({xyz.shape[0]} points, all NaN, inf or beyond {MAX_COORD:g} m)"
        )
    xyz = np.ascontiguousarray(xyz[keep])
    if rgb is not None:
        rgb = np.ascontiguousarray(_normalise_rgb(rgb[keep]))
    return xyz, rgb


def to_o3d(cloud: Cloud) -> o3d.geometry.PointCloud:
    """Any cloud -> a new open3d PointCloud with finite points only (and colours if present)."""
    xyz, rgb = as_points(cloud)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    if rgb is not None:
        pcd.colors = o3d.utility.Vector3dVector(rgb)
    return pcd


def to_array(cloud: Cloud) -> np.ndarray:
    """Any cloud -> an (N,3) or (N,6) float64 array of its finite points."""
    xyz, rgb = as_points(cloud)
    return xyz if rgb is None else np.hstack([xyz, rgb])


def voxel_down(pcd: o3d.geometry.PointCloud, voxel: float) -> o3d.geometry.PointCloud:
    """open3d's voxel downsampling, with a CloudError instead of its RuntimeError when the
    cloud spans more voxels per axis than its int32 grid holds."""
    # open3d's bounds: the same min/max as numpy's, ~50x cheaper on its point buffer.
    extent = float(np.max(pcd.get_max_bound() - pcd.get_min_bound())) if len(pcd.points) else 0.0
    if voxel * float(np.iinfo(np.int32).max) < extent + voxel:
        raise CloudError(
            f"cloud spans {extent:.3g} m, too many {voxel * 1000:.3g} mm voxels: crop it or use a larger voxel"
        )
    return pcd.voxel_down_sample(voxel)


def is_organized(cloud: Cloud) -> bool:
    """True for (H,W,3)/(H,W,6) arrays."""
    return isinstance(cloud, np.ndarray) and cloud.ndim == 3 and cloud.shape[-1] in (3, 6)


def transform_points(xyz: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Apply the 4x4 pose ``T`` to (N,3) points."""
    return xyz @ T[:3, :3].T + T[:3, 3]


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of a depth camera; metres = raw depth / ``depth_scale`` (1000: mm)."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    depth_scale: float = 1000.0

    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def to_dict(self) -> dict[str, float | int]:
        """The ``intrinsics.json`` fields."""
        return {
            "fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
            "width": self.width, "height": self.height, "depth_scale": self.depth_scale,
        }

    @classmethod
    def from_dict(cls, data: Any) -> Intrinsics:
        """Read the ``intrinsics.json`` fields (``fx fy cx cy width height depth_scale``)."""
        if not isinstance(data, dict):
            raise CloudError("intrinsics must be a JSON object with fx fy cx cy width height depth_scale")
        missing = [k for k in ("fx", "fy", "cx", "cy", "width", "height") if k not in data]
        if missing:
            raise CloudError(f"intrinsics lack {', '.join(missing)} (need fx fy cx cy width height depth_scale)")
        try:
            out = cls(
                fx=float(data["fx"]), fy=float(data["fy"]), cx=float(data["cx"]), cy=float(data["cy"]),
                width=int(data["width"]), height=int(data["height"]),
                depth_scale=float(data.get("depth_scale", 1000.0)),
            )
        except (TypeError, ValueError) as err:
            raise CloudError(f"intrinsics have a non-numeric field: {err}") from None
        if not all(math.isfinite(v) for v in (out.fx, out.fy, out.cx, out.cy, out.depth_scale)):
            raise CloudError("intrinsics need finite fx, fy, cx, cy and depth_scale")
        if min(out.fx, out.fy, out.depth_scale) <= 0 or min(out.width, out.height) <= 0:
            raise CloudError("intrinsics need positive fx, fy, width, height and depth_scale")
        return out


def depth_to_cloud(depth_m: np.ndarray, intrinsics: Intrinsics, color: np.ndarray | None = None) -> np.ndarray:
    """Back-project a depth image (H,W) in metres (0/NaN = missing) -> organized (H,W,3|6) cloud.

    ``color`` is (H,W,3) uint8 or float in [0,1]; the cloud is in the camera frame (z forward).
    """
    depth = np.asarray(depth_m, dtype=np.float64)
    if depth.ndim != 2:
        raise CloudError(f"a depth image must be 2-D; got shape {depth.shape}")
    h, w = depth.shape
    _check_size(h * w)
    depth = np.where(np.isfinite(depth) & (depth > 0), depth, np.nan)
    v, u = np.mgrid[0:h, 0:w].astype(np.float64)
    x = (u - intrinsics.cx) / intrinsics.fx * depth
    y = (v - intrinsics.cy) / intrinsics.fy * depth
    xyz = np.stack([x, y, depth], axis=-1)
    if color is None:
        return xyz
    col = np.asarray(color)
    if col.shape[:2] != (h, w):
        raise CloudError(f"colour image {col.shape[:2]} and depth image {(h, w)} differ in size")
    if col.ndim == 2:
        col = np.repeat(col[..., None], 3, axis=-1)
    col = col[..., :3]
    colf = col.astype(np.float64) / 255.0 if np.issubdtype(col.dtype, np.integer) else col.astype(np.float64)
    return np.concatenate([xyz, np.clip(colf, 0.0, 1.0)], axis=-1)
