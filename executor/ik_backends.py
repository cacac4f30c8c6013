"""Pose-IK backends for ``executor.ik.solve``: Pinocchio damped least squares, plain mink.

Each backend is built once per (robot, site) and keeps its model, data and scratch arrays, so a
query allocates little. Both return ``(q, success, iterations, error_pos, error_rot)`` with
the errors measured the same way: position distance (m) and rotation angle (rad) between the
site pose and the target, both in the robot base frame.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import mink
import mujoco
import numpy as np
import pinocchio as pin
from scipy.linalg import get_lapack_funcs

from domains.se3 import rotation_angle
from robots import Robot
from robots.pinocchio_model import arm_model

# LAPACK Cholesky solve of a symmetric positive definite system: 3x faster than np.linalg.solve at 6x6
_posv = get_lapack_funcs("posv", (np.eye(2),))
# the bare ufunc reduction: ndarray.any() goes through a Python wrapper costing about 1 us
_any = np.logical_or.reduce
# weight of the rotation term (3 - trace, about angle^2) against squared metres in the library search
_LIBRARY_ROT_WEIGHT = 0.01


@dataclass(frozen=True)
class RawResult:
    """A backend's answer: joint vector (rad, the arm's joints), success, iterations, errors (m, rad)."""

    q: np.ndarray
    success: bool
    iterations: int
    error_pos: float
    error_rot: float


class PoseSolver(Protocol):
    """One arm's pose-IK solver (built once, queried many times)."""

    lower: np.ndarray  # (7,) joint lower limits, rad
    upper: np.ndarray  # (7,) joint upper limits, rad
    mid: np.ndarray  # (7,) joint mid-range, rad (the default seed)
    # clock of the time budget: wall time; benchmarks on a loaded machine may use CPU time
    clock: Callable[[], float]

    def solve(
        self,
        T_target: np.ndarray,
        q_seed: np.ndarray,
        tol_pos: float,
        tol_rot: float,
        timeout: float,
    ) -> RawResult:
        """Solve for the 4x4 base-frame target from ``q_seed`` (7,) within ``timeout`` seconds."""
        ...


class PinocchioDLS:
    """Damped least squares on the reduced 7-DoF Pinocchio arm model, with early random restarts.

    Inner step (local frame): e = log6(T_site^-1 T_target), J = frame Jacobian (LOCAL),
    dq = J^T (J J^T + lambda I)^-1 e with Levenberg-Marquardt damping lambda = c |e|^2 + lambda0
    (large far from the target, vanishing near it). Joint limits are an active set: a joint the
    step would push past its limit is stopped there and the step is re-solved for the others
    (plain clamping stalls at the limits). An attempt is abandoned early, when it is not done
    within ``max_iter`` iterations or stops improving. Restarts start first from the
    ``library_restarts`` configurations of a fixed sample whose site poses are nearest the target,
    then from uniformly random configurations. Library and restart sequence come from fixed
    seeds, so a query's answer does not depend on earlier queries (only on whether the time
    budget runs out first).
    """

    def __init__(
        self,
        robot: Robot,
        arm: str,
        site: str,
        *,
        max_iter: int = 12,
        stall_window: int = 4,
        stall_ratio: float = 0.3,
        damping_gain: float = 0.01,
        lambda0: float = 1e-6,
        restart_seed: int = 0,
        library_size: int = 2000,
        library_restarts: int = 8,
    ) -> None:
        self.model = arm_model(robot, arm)
        self.data = self.model.createData()
        self.frame_id = self.model.getFrameId(site)
        self.lower = self.model.lowerPositionLimit.copy()
        self.upper = self.model.upperPositionLimit.copy()
        self.mid = 0.5 * (self.lower + self.upper)
        self.clock: Callable[[], float] = time.perf_counter  # the budget's clock (wall time)
        self._eye6 = np.eye(6)
        self.max_iter = max_iter
        self.stall_window = stall_window
        self.stall_ratio = stall_ratio
        self.damping_gain = damping_gain
        self.lambda0 = lambda0
        self.restart_seed = restart_seed
        self.library_restarts = library_restarts
        self._build_library(library_size)

    def _build_library(self, size: int) -> None:
        """Sample ``size`` configurations (fixed seed) and their site poses, to seed restarts near a target."""
        rng = np.random.default_rng(12345)
        self.lib_q = rng.uniform(self.lower, self.upper, size=(size, self.lower.size))
        # cost(k) = |p_k - p|^2 + w (3 - trace(R_k^T R)) = F[k] . [-2p, -w vec(R), 1] + |p|^2 + 3w,
        # so one matrix-vector product ranks the library (rows: p_k, vec(R_k), |p_k|^2)
        self._lib_features = np.empty((size, 13))
        for i, q in enumerate(self.lib_q):
            pin.forwardKinematics(self.model, self.data, q)
            M = pin.updateFramePlacement(self.model, self.data, self.frame_id)
            p = M.translation
            self._lib_features[i, :3] = p
            self._lib_features[i, 3:12] = M.rotation.ravel()
            self._lib_features[i, 12] = p @ p

    def _library_seeds(self, T_target: np.ndarray, n: int) -> np.ndarray:
        """The ``n`` library configurations whose site pose is closest to the target (m^2 + 0.01 m^2/rad^2)."""
        w = np.empty(13)
        w[:3] = -2.0 * T_target[:3, 3]
        w[3:12] = -_LIBRARY_ROT_WEIGHT * T_target[:3, :3].ravel()
        w[12] = 1.0
        cost = self._lib_features.dot(w)  # up to a constant
        idx = np.argpartition(cost, n)[:n]
        return self.lib_q[idx[np.argsort(cost[idx])]]

    def _limited_step(
        self, J: np.ndarray, err: np.ndarray, q: np.ndarray, qn: np.ndarray, lam: float
    ) -> np.ndarray:
        """Active set: stop the joints that would pass a limit at it, re-solve the step for the others.

        Zeroing a Jacobian column removes the joint from the least-squares problem; two passes
        catch joints pushed past a limit by the re-solved step; the rest is clamped.
        """
        lower, upper = self.lower, self.upper
        target = np.minimum(np.maximum(qn, lower), upper)
        held = target != qn
        free = ~held
        for _ in range(2):
            base = np.where(held, target, q)  # held joints at their limit, the others as they are
            Jf = J * free  # held joints' columns zeroed
            A = Jf.dot(Jf.T)
            A += lam * self._eye6
            qn = base + _posv(A, err - J.dot(base - q))[1].dot(Jf)
            target = np.minimum(np.maximum(qn, lower), upper)
            more = target != qn
            if not _any(more):
                break
            held |= more
            free = ~held
        return target

    def solve(
        self,
        T_target: np.ndarray,
        q_seed: np.ndarray,
        tol_pos: float,
        tol_rot: float,
        timeout: float,
    ) -> RawResult:
        """Solve for the 4x4 base-frame target from ``q_seed`` (7,) within ``timeout`` seconds."""
        now = self.clock
        deadline = now() + timeout
        model, data, fid = self.model, self.data, self.frame_id
        target = pin.SE3(T_target)
        fk, place, jac, log6 = (
            pin.forwardKinematics,
            pin.updateFramePlacement,
            pin.computeFrameJacobian,
            pin.log6,
        )
        local = pin.ReferenceFrame.LOCAL
        gain, lambda0, eye6, posv, dot = self.damping_gain, self.lambda0, self._eye6, _posv, np.dot
        lower, upper = self.lower, self.upper
        tp2, tr2 = tol_pos * tol_pos, tol_rot * tol_rot
        window, ratio, max_iter = self.stall_window, self.stall_ratio, self.max_iter
        rng: np.random.Generator | None = None
        seeds: np.ndarray | None = None
        attempt = 0

        q = np.minimum(np.maximum(q_seed, self.lower), self.upper)
        best_q, best_p2, best_r2, best_cost = q.copy(), np.inf, np.inf, np.inf
        iterations = 0
        history = [np.inf] * window
        while True:
            for k in range(max_iter):
                fk(model, data, q)
                M = place(model, data, fid).actInv(target)  # site -> target, in the site frame
                err = log6(M).vector
                # scalars on plain floats: numpy calls cost ~1 us each on 3-6 numbers
                e0, e1, e2, e3, e4, e5 = err.tolist()
                t0, t1, t2 = M.translation.tolist()  # |R^T (p_target - p)| = position error
                p2 = t0 * t0 + t1 * t1 + t2 * t2
                r2 = e3 * e3 + e4 * e4 + e5 * e5
                iterations += 1
                if p2 <= tp2 and r2 <= tr2:
                    return RawResult(q.copy(), True, iterations, math.sqrt(p2), math.sqrt(r2))
                cost = p2 + r2
                if cost < best_cost:
                    best_q[:], best_p2, best_r2, best_cost = q, p2, r2, cost
                if now() > deadline:
                    return RawResult(
                        best_q, False, iterations, math.sqrt(best_p2), math.sqrt(best_r2)
                    )
                # stalled: the squared error did not shrink enough over the last `window` steps
                slot = k % window
                if k >= window and cost > ratio * history[slot]:
                    break
                history[slot] = cost
                lam = gain * (e0 * e0 + e1 * e1 + e2 * e2 + r2) + lambda0
                J = jac(model, data, q, fid, local)
                qn = q + posv(dot(J, J.T) + lam * eye6, err)[1].dot(J)
                if _any(qn < lower) or _any(qn > upper):
                    q = self._limited_step(J, err, q, qn, lam)
                else:
                    q = qn
            attempt += 1
            if attempt <= self.library_restarts:
                if seeds is None:
                    seeds = self._library_seeds(T_target, self.library_restarts)
                q = seeds[attempt - 1].copy()
                continue
            if rng is None:
                rng = np.random.default_rng(self.restart_seed)
            q = rng.uniform(self.lower, self.upper)


class MinkPoseIK:
    """Plain mink: ``mink.solve_ik`` iterated on a frame task with configuration limits (the baseline).

    Runs on the robot's MuJoCo model (all joints; only the arm's move the site), with the standard
    FrameTask (position and orientation cost 1), dt = 1 and the DAQP QP solver, until the
    tolerance is met or the time budget is spent. No restarts: that is mink as one would use it.
    """

    def __init__(
        self, robot: Robot, arm: str, site: str, *, dt: float = 1.0, damping: float = 1e-6
    ) -> None:
        self.mj_model = mujoco.MjModel.from_xml_path(str(robot.mjcf_path))
        self.configuration = mink.Configuration(self.mj_model)
        self.task = mink.FrameTask(site, "site", position_cost=1.0, orientation_cost=1.0)
        self.limits = [mink.ConfigurationLimit(self.mj_model)]
        self.site = site
        self.dt = dt
        self.damping = damping
        joints = robot.arms[arm].joints
        self.qadr = np.array([self.mj_model.joint(j).qposadr[0] for j in joints])
        ranges = np.array([self.mj_model.jnt_range[self.mj_model.joint(j).id] for j in joints])
        self.lower, self.upper = ranges[:, 0].copy(), ranges[:, 1].copy()
        self.mid = 0.5 * (self.lower + self.upper)
        self.clock: Callable[[], float] = time.perf_counter  # the budget's clock (wall time)
        home = robot.home()
        self.q0 = self.mj_model.qpos0.copy()
        for name, value in home.items():
            self.q0[self.mj_model.joint(name).qposadr[0]] = value
        self.site_id = self.mj_model.site(site).id

    def solve(
        self,
        T_target: np.ndarray,
        q_seed: np.ndarray,
        tol_pos: float,
        tol_rot: float,
        timeout: float,
    ) -> RawResult:
        """Solve for the 4x4 base-frame target from ``q_seed`` (7,) within ``timeout`` seconds."""
        deadline = self.clock() + timeout
        q = self.q0.copy()
        q[self.qadr] = np.clip(q_seed, self.lower, self.upper)
        cfg = self.configuration
        cfg.update(q)
        self.task.set_target(mink.SE3.from_matrix(np.asarray(T_target, dtype=float)))
        data = cfg.data
        iterations = 0
        while True:
            p = data.site_xpos[self.site_id]
            R = data.site_xmat[self.site_id].reshape(3, 3)
            e_pos = float(np.linalg.norm(T_target[:3, 3] - p))
            e_rot = rotation_angle(R.T @ T_target[:3, :3])
            if (e_pos <= tol_pos and e_rot <= tol_rot) or self.clock() > deadline:
                break
            vel = mink.solve_ik(
                cfg, [self.task], self.dt, "daqp", damping=self.damping, limits=self.limits
            )
            cfg.integrate_inplace(vel, self.dt)
            iterations += 1
        success = e_pos <= tol_pos and e_rot <= tol_rot
        return RawResult(cfg.q[self.qadr].copy(), success, iterations, e_pos, e_rot)


BACKENDS: dict[str, type[PinocchioDLS] | type[MinkPoseIK]] = {
    "pinocchio-dls": PinocchioDLS,
    "mink": MinkPoseIK,
}
