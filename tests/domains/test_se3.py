"""SE(3) helpers: Eq. 15 Euler angles, quaternions, log/exp, inverses."""

from __future__ import annotations

import math

import numpy as np
import pytest

from domains.errors import InputError
from domains.se3 import (
    axis_angle_to_matrix,
    check_rigid,
    euler_to_matrix,
    exp_se3,
    exp_so3,
    inv_T,
    is_rigid,
    log_se3,
    log_so3,
    make_T,
    matrix_to_euler,
    matrix_to_quat,
    pose_error,
    quat_to_matrix,
    rot_x,
    rot_y,
    rot_z,
    rotation_angle,
)


def _random_rotations(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    return [quat_to_matrix(x) for x in q]


def test_euler_matrix_is_rz_ry_rx_per_eq15() -> None:
    psi, theta, phi = 0.3, -0.7, 2.1
    R = euler_to_matrix(psi, theta, phi)
    assert np.allclose(R, rot_z(phi) @ rot_y(theta) @ rot_x(psi))
    # Eq. 15 read straight off the matrix entries.
    assert math.isclose(math.atan2(R[2, 1], R[2, 2]), psi)
    assert math.isclose(-math.asin(R[2, 0]), theta)
    assert math.isclose(math.atan2(R[1, 0], R[0, 0]), phi)


def test_euler_round_trip_on_random_rotations() -> None:
    for R in _random_rotations(200):
        back = euler_to_matrix(*matrix_to_euler(R))
        assert np.allclose(back, R, atol=1e-12)


@pytest.mark.parametrize("theta", [math.pi / 2, -math.pi / 2])
def test_euler_round_trip_in_gimbal_lock(theta: float) -> None:
    R = euler_to_matrix(0.4, theta, -1.1)
    psi2, theta2, phi2 = matrix_to_euler(R)
    assert math.isclose(theta2, theta, abs_tol=1e-9)
    assert phi2 == 0.0  # the convention: psi carries the whole free angle
    assert np.allclose(euler_to_matrix(psi2, theta2, phi2), R, atol=1e-12)


def test_euler_known_angles_recovered_away_from_lock() -> None:
    angles = (math.radians(2.21), math.radians(1.36), math.radians(31.47))  # Eq. 20's estimate
    assert np.allclose(matrix_to_euler(euler_to_matrix(*angles)), angles, atol=1e-12)


def test_quaternion_round_trip_and_sign() -> None:
    for R in _random_rotations(100, seed=1):
        q = matrix_to_quat(R)
        assert q[0] >= 0.0 and math.isclose(float(np.linalg.norm(q)), 1.0)
        assert np.allclose(quat_to_matrix(q), R, atol=1e-12)
    assert np.allclose(matrix_to_quat(rot_z(math.pi)), [0.0, 0.0, 0.0, 1.0], atol=1e-12)


def test_log_exp_so3_round_trip_including_pi() -> None:
    for R in _random_rotations(100, seed=2) + [rot_x(math.pi), rot_y(math.pi - 1e-8), np.eye(3)]:
        w = log_so3(R)
        assert np.linalg.norm(w) <= math.pi + 1e-9
        assert np.allclose(exp_so3(w), R, atol=1e-7)


def test_log_exp_se3_round_trip() -> None:
    rng = np.random.default_rng(3)
    for R in _random_rotations(50, seed=3):
        T = make_T(R, rng.normal(size=3))
        assert np.allclose(exp_se3(log_se3(T)), T, atol=1e-9)


def test_inverse_and_rigidity() -> None:
    T = make_T(axis_angle_to_matrix([1, 2, 3], 0.8), [0.1, -0.2, 0.3])
    assert np.allclose(inv_T(T) @ T, np.eye(4))
    assert is_rigid(T)
    bad = T.copy()
    bad[0, 0] *= 1.01
    assert not is_rigid(bad)
    with pytest.raises(InputError, match="not a rigid transform"):
        check_rigid(bad, "pose")
    with pytest.raises(InputError, match="4x4"):
        check_rigid(np.eye(3), "pose")


def test_rotation_angle_and_pose_error() -> None:
    assert math.isclose(rotation_angle(rot_z(math.radians(30))), math.radians(30))
    d, a = pose_error(make_T(None, [0, 0, 0]), make_T(rot_x(0.5), [0.003, 0.004, 0]))
    assert math.isclose(d, 0.005) and math.isclose(a, 0.5)
