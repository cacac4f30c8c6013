"""Small SE(3) helpers of the executor (4x4 homogeneous matrices, MuJoCo wxyz quaternions)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

FloatArray = NDArray[np.float64]


def pose(
    R: FloatArray | None = None, p: FloatArray | list[float] | tuple[float, ...] | None = None
) -> FloatArray:
    """A 4x4 pose from a 3x3 rotation and a translation (m)."""
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    if p is not None:
        T[:3, 3] = p
    return T


def inv(T: FloatArray) -> FloatArray:
    """Inverse of a rigid 4x4 pose."""
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def rot_z(angle: float) -> FloatArray:
    """4x4 rotation about z by ``angle`` (rad)."""
    c, s = np.cos(angle), np.sin(angle)
    return pose(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]))


def rot_x(angle: float) -> FloatArray:
    """4x4 rotation about x by ``angle`` (rad)."""
    c, s = np.cos(angle), np.sin(angle)
    return pose(np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]))


def trans(x: float, y: float, z: float) -> FloatArray:
    """4x4 translation (m)."""
    return pose(None, [x, y, z])


def from_pos_quat(p: FloatArray, q_wxyz: FloatArray) -> FloatArray:
    """4x4 pose from a position and a MuJoCo (w, x, y, z) quaternion."""
    q = np.asarray(q_wxyz, dtype=float)
    return pose(Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix(), p)


def quat_wxyz(T: FloatArray) -> FloatArray:
    """MuJoCo (w, x, y, z) quaternion of a pose's rotation."""
    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    return np.array([w, x, y, z])


def angle_between(R1: FloatArray, R2: FloatArray) -> float:
    """Geodesic angle (rad) between two rotations."""
    c = (np.trace(R1.T @ R2) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def yaw_about(T_a_b: FloatArray) -> float:
    """Rotation (rad) of frame b about frame a's z axis (the x axis projected onto a's xy plane)."""
    x = T_a_b[:3, 0]
    return float(np.arctan2(x[1], x[0]))


def wrap(angle: float, period: float = 2 * np.pi) -> float:
    """``angle`` wrapped into [-period/2, period/2)."""
    return float((angle + period / 2) % period - period / 2)
