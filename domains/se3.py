"""Small SE(3) helpers shared by every package: 4x4 poses, Euler angles of Eq. 15, quaternions, log/exp.

Conventions: poses are (4, 4) homogeneous matrices, `T_a_b` maps frame b into frame a; lengths
in metres, angles in radians. Euler angles follow the paper's Eq. 15: psi about X, theta about
Y, phi about Z with R = Rz(phi) @ Ry(theta) @ Rx(psi). Quaternions are (w, x, y, z), unit norm.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from domains.errors import InputError

#: A float array (a pose, a rotation, a vector): the type of poses in signatures.
FloatArray = NDArray[np.float64]
ArrayLike = np.ndarray | Sequence[float] | Sequence[Sequence[float]]

#: Below this |cos theta| the Eq. 15 angles are in gimbal lock (theta = +-90 deg).
GIMBAL_EPS = 1e-9


def rot_x(angle: float) -> np.ndarray:
    """(3, 3) rotation by `angle` (rad) about X."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(angle: float) -> np.ndarray:
    """(3, 3) rotation by `angle` (rad) about Y."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(angle: float) -> np.ndarray:
    """(3, 3) rotation by `angle` (rad) about Z."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def make_T(rotation: ArrayLike | None = None, translation: ArrayLike | None = None) -> np.ndarray:
    """(4, 4) pose from a (3, 3) rotation (identity if None) and a (3,) translation in m (zero if None)."""
    T = np.eye(4)
    if rotation is not None:
        R = np.asarray(rotation, dtype=np.float64)
        if R.shape != (3, 3):
            raise InputError(f"rotation must be 3x3; got shape {R.shape}")
        T[:3, :3] = R
    if translation is not None:
        t = np.asarray(translation, dtype=np.float64).reshape(-1)
        if t.shape != (3,):
            raise InputError(f"translation must have 3 components; got {t.shape[0]}")
        T[:3, 3] = t
    return T


def inv_T(T: ArrayLike) -> np.ndarray:
    """Inverse of a rigid (4, 4) pose (uses R^T, not a general matrix inverse)."""
    M = np.asarray(T, dtype=np.float64)
    R, t = M[:3, :3], M[:3, 3]
    out = np.eye(4)
    out[:3, :3] = R.T
    out[:3, 3] = -R.T @ t
    return out


def is_rigid(T: ArrayLike, tol: float = 1e-6) -> bool:
    """True if `T` is a (4, 4) proper rigid motion (orthonormal R, det +1, last row 0 0 0 1)."""
    M = np.asarray(T, dtype=np.float64)
    if M.shape != (4, 4) or not np.all(np.isfinite(M)):
        return False
    R = M[:3, :3]
    return bool(
        np.allclose(R.T @ R, np.eye(3), atol=tol)
        and abs(np.linalg.det(R) - 1.0) < tol
        and np.allclose(M[3], [0.0, 0.0, 0.0, 1.0], atol=tol)
    )


def check_rigid(T: ArrayLike, what: str = "pose", tol: float = 1e-6) -> np.ndarray:
    """`T` as a float (4, 4) array; raises InputError naming `what` if it is not a rigid motion."""
    M = np.asarray(T, dtype=np.float64)
    if M.shape != (4, 4):
        raise InputError(f"{what} must be a 4x4 matrix; got shape {M.shape}")
    if not is_rigid(M, tol):
        raise InputError(f"{what} is not a rigid transform (rotation not orthonormal or last row not 0 0 0 1)")
    return M


def euler_to_matrix(psi: float, theta: float, phi: float) -> np.ndarray:
    """(3, 3) R = Rz(phi) Ry(theta) Rx(psi), the inverse of Eq. 15 (angles in rad)."""
    return rot_z(phi) @ rot_y(theta) @ rot_x(psi)


def matrix_to_euler(T_or_R: ArrayLike) -> tuple[float, float, float]:
    """(psi, theta, phi) in rad per Eq. 15 from a (3, 3) rotation or (4, 4) pose.

    psi = atan2(R32, R33), theta = -asin(R31), phi = atan2(R21, R11). In gimbal lock
    (theta = +-90 deg) psi and phi are not separable: phi is set to 0 and psi carries the rest,
    so euler_to_matrix(*matrix_to_euler(R)) == R still holds.
    """
    M = np.asarray(T_or_R, dtype=np.float64)
    R = M[:3, :3]
    s = max(-1.0, min(1.0, float(R[2, 0])))
    theta = -math.asin(s)
    if math.hypot(R[0, 0], R[1, 0]) < GIMBAL_EPS:
        # R31 = -+1: only psi -+ phi is defined; take phi = 0.
        phi = 0.0
        psi = math.atan2(-R[1, 2], R[1, 1])  # the same for theta = +90 and -90 deg
        return (psi, theta, phi)
    psi = math.atan2(R[2, 1], R[2, 2])
    phi = math.atan2(R[1, 0], R[0, 0])
    return (psi, theta, phi)


def axis_angle_to_matrix(axis: ArrayLike, angle: float) -> np.ndarray:
    """(3, 3) rotation by `angle` (rad) about `axis` (any non-zero length)."""
    a = np.asarray(axis, dtype=np.float64).reshape(3)
    n = float(np.linalg.norm(a))
    if n == 0.0:
        raise InputError("rotation axis must be non-zero")
    return exp_so3(a / n * angle)


def rotation_angle(R_or_T: ArrayLike) -> float:
    """Angle (rad, in [0, pi]) of a rotation given as (3, 3) or the rotation part of a (4, 4)."""
    R = np.asarray(R_or_T, dtype=np.float64)[:3, :3]
    c = (float(np.trace(R)) - 1.0) / 2.0
    return math.acos(max(-1.0, min(1.0, c)))


def hat(w: ArrayLike) -> np.ndarray:
    """(3, 3) skew-symmetric matrix of a (3,) vector: hat(w) @ v == cross(w, v)."""
    x, y, z = np.asarray(w, dtype=np.float64).reshape(3)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def exp_so3(w: ArrayLike) -> np.ndarray:
    """(3, 3) rotation exp(hat(w)) of a rotation vector w (rad), by Rodrigues' formula."""
    w = np.asarray(w, dtype=np.float64).reshape(3)
    th = float(np.linalg.norm(w))
    K = hat(w)
    if th < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + math.sin(th) / th * K + (1.0 - math.cos(th)) / th**2 * (K @ K)


def log_so3(R_or_T: ArrayLike) -> np.ndarray:
    """(3,) rotation vector w with exp_so3(w) == R; |w| in [0, pi]."""
    R = np.asarray(R_or_T, dtype=np.float64)[:3, :3]
    th = rotation_angle(R)
    if th < 1e-9:
        return np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2.0
    if math.pi - th < 1e-6:
        # Near pi the antisymmetric part vanishes: take the axis from the symmetric part.
        B = (R + np.eye(3)) / 2.0
        i = int(np.argmax(np.diag(B)))
        axis = B[:, i] / math.sqrt(max(B[i, i], 1e-300))
        axis /= np.linalg.norm(axis)
        # Fix the sign with what is left of the antisymmetric part.
        v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
        if float(v @ axis) < 0.0:
            axis = -axis
        return axis * th
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    return v * (th / (2.0 * math.sin(th)))


def _left_jacobian(w: np.ndarray) -> np.ndarray:
    th = float(np.linalg.norm(w))
    K = hat(w)
    if th < 1e-9:
        return np.eye(3) + 0.5 * K
    return (
        np.eye(3)
        + (1.0 - math.cos(th)) / th**2 * K
        + (th - math.sin(th)) / th**3 * (K @ K)
    )


def exp_se3(xi: ArrayLike) -> np.ndarray:
    """(4, 4) pose exp of a twist xi = (vx, vy, vz, wx, wy, wz) (m, rad)."""
    xi = np.asarray(xi, dtype=np.float64).reshape(6)
    v, w = xi[:3], xi[3:]
    return make_T(exp_so3(w), _left_jacobian(w) @ v)


def log_se3(T: ArrayLike) -> np.ndarray:
    """(6,) twist (vx, vy, vz, wx, wy, wz) with exp_se3(log_se3(T)) == T."""
    M = np.asarray(T, dtype=np.float64)
    w = log_so3(M[:3, :3])
    v = np.linalg.solve(_left_jacobian(w), M[:3, 3])
    return np.concatenate([v, w])


def quat_to_matrix(q: ArrayLike) -> np.ndarray:
    """(3, 3) rotation from a quaternion (w, x, y, z); it is normalised first."""
    q = np.asarray(q, dtype=np.float64).reshape(4)
    n = float(np.linalg.norm(q))
    if n == 0.0:
        raise InputError("quaternion must be non-zero")
    w, x, y, z = q / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(R_or_T: ArrayLike) -> np.ndarray:
    """(4,) unit quaternion (w, x, y, z) with w >= 0 of a rotation (Shepperd's method)."""
    R = np.asarray(R_or_T, dtype=np.float64)[:3, :3]
    tr = float(np.trace(R))
    if tr > 0.0:
        s = math.sqrt(tr + 1.0) * 2.0
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2]) * 2.0
        q = np.array([(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s])
    elif R[1, 1] > R[2, 2]:
        s = math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2]) * 2.0
        q = np.array([(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s])
    else:
        s = math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1]) * 2.0
        q = np.array([(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s])
    q /= np.linalg.norm(q)
    return -q if q[0] < 0.0 else q


def pose_error(T_a: ArrayLike, T_b: ArrayLike) -> tuple[float, float]:
    """(translation distance in m, rotation angle in rad) between two (4, 4) poses."""
    A = np.asarray(T_a, dtype=np.float64)
    B = np.asarray(T_b, dtype=np.float64)
    return (float(np.linalg.norm(A[:3, 3] - B[:3, 3])), rotation_angle(A[:3, :3].T @ B[:3, :3]))


# ---- 4x4 shorthands (the executor composes many poses: T_a_b @ trans(...) @ rot_z_T(...)) ----
def trans(x: float, y: float, z: float) -> np.ndarray:
    """(4, 4) pure translation by (x, y, z) m."""
    return make_T(None, (x, y, z))


def rot_x_T(angle: float) -> np.ndarray:
    """(4, 4) pure rotation by `angle` (rad) about X."""
    return make_T(rot_x(angle))


def rot_z_T(angle: float) -> np.ndarray:
    """(4, 4) pure rotation by `angle` (rad) about Z."""
    return make_T(rot_z(angle))


def yaw_about(T_a_b: ArrayLike) -> float:
    """Rotation (rad) of frame b about frame a's Z axis: b's X axis projected onto a's XY plane."""
    x = np.asarray(T_a_b, dtype=np.float64)[:3, 0]
    return math.atan2(float(x[1]), float(x[0]))


def wrap(angle: float, period: float = 2 * math.pi) -> float:
    """`angle` wrapped into [-period/2, period/2)."""
    return float((angle + period / 2) % period - period / 2)
