"""Pose inverse kinematics for a robot's end-effector site.

Frames: ``T_base_target`` is the 4x4 pose of the site wanted in the robot base frame, which for
the robots of ``robots/`` is the MuJoCo world frame of their MJCF (Baxter: URDF link ``base``).
``q`` is the arm's joint vector in the order of ``robot.arms[arm].joints`` (rad).

Backends come from ``executor.ik_backends.BACKENDS`` ("pinocchio-dls", the default, chosen by
measurement in ``benchmarks/ik.py``; "mink"). One solver per (robot, site, backend) is built on
first use and cached.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from domains.errors import IKError
from executor.ik_backends import BACKENDS, PoseSolver
from robots import Robot

DEFAULT_BACKEND = "pinocchio-dls"

_SOLVERS: dict[tuple[str, str, str, str], PoseSolver] = {}


@dataclass(frozen=True)
class IKResult:
    """An IK answer: ``q`` (7,) the arm's joints (rad), success, iterations, position (m) and rotation (rad) errors."""

    q: np.ndarray
    success: bool
    iterations: int
    error_pos: float
    error_rot: float


def arm_for_site(robot: Robot, site: str) -> str:
    """The name of the arm whose end-effector site is ``site``; IKError listing the valid sites otherwise."""
    for name, arm in robot.arms.items():
        if arm.site == site:
            return name
    known = ", ".join(arm.site for arm in robot.arms.values())
    raise IKError(f"unknown site {site!r} for robot {robot.name!r}; known: {known}")


def solver(robot: Robot, site: str, backend: str = DEFAULT_BACKEND) -> PoseSolver:
    """The cached pose-IK solver of ``robot``'s ``site`` for ``backend``."""
    if backend not in BACKENDS:
        raise IKError(f"unknown IK backend {backend!r}; known: {', '.join(sorted(BACKENDS))}")
    arm = arm_for_site(robot, site)
    key = (robot.name, str(robot.mjcf_path), site, backend)
    if key not in _SOLVERS:
        _SOLVERS[key] = BACKENDS[backend](robot, arm, site)
    return _SOLVERS[key]


def _check_pose(T: np.ndarray) -> np.ndarray:
    """``T`` as a float (4, 4) array after checking it is a finite rigid transform (IKError otherwise)."""
    T = np.asarray(T, dtype=float)
    if T.shape != (4, 4):
        raise IKError(f"target must be a finite 4x4 pose, got shape {T.shape}")
    # plain floats: an order of magnitude faster than numpy on 16 numbers (this runs per query)
    (a, b, c, x), (d, e, f, y), (g, h, i, z), last = T.tolist()
    if not all(map(math.isfinite, (a, b, c, x, d, e, f, y, g, h, i, z))):
        raise IKError("target must be a finite 4x4 pose, got NaN or infinity")
    ortho = max(
        abs(a * a + d * d + g * g - 1.0),
        abs(b * b + e * e + h * h - 1.0),
        abs(c * c + f * f + i * i - 1.0),
        abs(a * b + d * e + g * h),
        abs(a * c + d * f + g * i),
        abs(b * c + e * f + h * i),
    )
    det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)
    if ortho > 1e-6 or det < 0.0 or last != [0.0, 0.0, 0.0, 1.0]:
        raise IKError(
            "target is not a rigid transform (rotation not orthonormal or last row not 0 0 0 1)"
        )
    return T


def solve(
    robot: Robot,
    site: str,
    T_base_target: np.ndarray,
    *,
    q_seed: np.ndarray | None = None,
    tol_pos: float = 1e-5,
    tol_rot: float = 1e-5,
    timeout: float = 0.005,
    backend: str = DEFAULT_BACKEND,
) -> IKResult:
    """Joint angles putting ``site`` at ``T_base_target`` (4x4, base frame) within tol_pos (m) and tol_rot (rad).

    q_seed: (7,) start (default: the arm's joint mid-range); timeout: time budget (s) for the
    search including restarts. An unreachable target gives ``success=False`` with the closest
    configuration found, not an exception; IKError is for bad input (unknown site, not a pose).
    """
    T = _check_pose(T_base_target)
    if tol_pos <= 0 or tol_rot <= 0 or timeout <= 0:
        raise IKError(
            f"tolerances and timeout must be positive, got {tol_pos}, {tol_rot}, {timeout}"
        )
    s = _SOLVERS.get((robot.name, str(robot.mjcf_path), site, backend)) or solver(
        robot, site, backend
    )
    if q_seed is None:
        seed = s.mid
    else:
        seed = np.asarray(q_seed, dtype=float)
        if seed.shape != s.mid.shape or not all(map(math.isfinite, seed.tolist())):
            raise IKError(
                f"q_seed must be {s.mid.shape[0]} finite joint angles, got shape {seed.shape}"
            )
    raw = s.solve(T, seed, tol_pos, tol_rot, timeout)
    raw.q.setflags(write=False)  # the backend hands over a fresh array
    return IKResult(raw.q, raw.success, raw.iterations, raw.error_pos, raw.error_rot)
