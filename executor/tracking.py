"""Differential IK with mink for trajectory tracking: one arm follows a sequence of site poses.

Per waypoint, mink solves a QP on joint velocities: a frame task on the arm's site (the pose
to follow), a light posture task (towards the arm's home: keeps the redundancy tame), and as
inequality limits the joint ranges, the joint velocity limits of the model and collision
avoidance of the arm against the other arm, the torso, the head and the table. Joints other
than the arm's are frozen (equality constraint), so the other arm keeps its configuration.
All poses are in the robot base frame (= the MuJoCo world frame).
"""

from __future__ import annotations

from dataclasses import dataclass

import mink
import mujoco
import numpy as np

from domains.errors import IKError
from domains.se3 import rotation_angle
from executor.ik import arm_for_site
from robots import Robot
from robots.mjcf import velocity_limits

# geoms of these bodies (not their subtrees) are obstacles for either arm, when present
_OBSTACLE_BODIES = ("torso", "head", "table")


@dataclass(frozen=True)
class Tracked:
    """A tracked trajectory: ``q`` (n, 7) arm joints (rad), per-waypoint site errors (m, rad)."""

    q: np.ndarray
    error_pos: np.ndarray
    error_rot: np.ndarray


def _collision_geoms(model: mujoco.MjModel, geom_ids: list[int]) -> list[int]:
    return [g for g in geom_ids if model.geom_contype[g] != 0 or model.geom_conaffinity[g] != 0]


class Tracker:
    """mink differential IK for one arm of ``robot`` on ``model`` (default: the robot's scene)."""

    def __init__(
        self,
        robot: Robot,
        site: str,
        model: mujoco.MjModel | None = None,
        *,
        posture_cost: float = 1e-3,
        min_distance: float = 0.01,
        collision: bool = True,
    ) -> None:
        self.robot = robot
        self.site = site
        self.arm = robot.arms[arm_for_site(robot, site)]
        self.model = (
            model if model is not None else mujoco.MjModel.from_xml_path(str(robot.scene_path))
        )
        m = self.model
        self.configuration = mink.Configuration(m)
        self.frame_task = mink.FrameTask(
            site, "site", position_cost=1.0, orientation_cost=1.0, lm_damping=1e-3
        )
        self.posture_task = mink.PostureTask(m, cost=posture_cost)
        self.qadr = np.array([m.joint(j).qposadr[0] for j in self.arm.joints])
        ranges = m.jnt_range[[m.joint(j).id for j in self.arm.joints]]
        self.lower, self.upper = ranges[:, 0].copy(), ranges[:, 1].copy()
        dofs = {int(m.joint(j).dofadr[0]) for j in self.arm.joints}
        frozen = [i for i in range(m.nv) if i not in dofs]
        self.constraints = [mink.DofFreezingTask(m, dof_indices=frozen)] if frozen else []
        vmax = velocity_limits(m)
        self.limits: list[mink.Limit] = [
            mink.ConfigurationLimit(m),
            mink.VelocityLimit(m, {j: vmax[j] for j in self.arm.joints if j in vmax}),
        ]
        if collision:
            pairs = self._collision_pairs()
            if pairs:
                self.limits.append(
                    mink.CollisionAvoidanceLimit(
                        m,
                        geom_pairs=pairs,
                        minimum_distance_from_collisions=min_distance,
                        collision_detection_distance=min_distance + 0.05,
                    )
                )

    def _collision_pairs(self) -> list[tuple[list[int], list[int]]]:
        """(this arm's collision geoms, obstacle geoms): other arms, torso, head, table."""
        m = self.model
        root = m.body(self.arm_root(self.arm.joints[0])).id
        mine = _collision_geoms(m, mink.get_subtree_geom_ids(m, root))
        others: list[int] = []
        for arm in self.robot.arms.values():
            if arm.name != self.arm.name:
                other_root = m.body(self.arm_root(arm.joints[0])).id
                others += _collision_geoms(m, mink.get_subtree_geom_ids(m, other_root))
        for name in _OBSTACLE_BODIES:
            bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
            if bid >= 0:
                others += _collision_geoms(m, mink.get_body_geom_ids(m, bid))
        return [(mine, others)] if mine and others else []

    def arm_root(self, first_joint: str) -> str:
        """Name of the body that the arm's first joint moves (the root of the arm's subtree)."""
        return self.model.body(self.model.jnt_bodyid[self.model.joint(first_joint).id]).name

    def track(
        self,
        poses: np.ndarray,
        q0: np.ndarray,
        dt: float,
        *,
        q_rest: dict[str, float] | None = None,
        substeps: int = 1,
    ) -> Tracked:
        """Follow ``poses`` (n, 4, 4), one every ``dt`` s, from arm joints ``q0`` (7,); others at ``q_rest``."""
        poses = np.asarray(poses, dtype=float)
        if poses.ndim != 3 or poses.shape[1:] != (4, 4) or not np.isfinite(poses).all():
            raise IKError(f"poses must be finite (n, 4, 4), got shape {poses.shape}")
        if dt <= 0 or substeps < 1:
            raise IKError(f"dt must be positive and substeps >= 1, got {dt}, {substeps}")
        m = self.model
        q = m.qpos0.copy()
        rest = dict(self.robot.home())
        rest.update(q_rest or {})
        for name, value in rest.items():
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid >= 0:
                q[m.jnt_qposadr[jid]] = value
        q[self.qadr] = np.clip(q0, self.lower, self.upper)
        cfg = self.configuration
        cfg.update(q)
        posture = q.copy()
        posture[self.qadr] = self.arm.home
        self.posture_task.set_target(posture)
        tasks = [self.frame_task, self.posture_task]
        n = len(poses)
        out_q = np.empty((n, len(self.qadr)))
        e_pos, e_rot = np.empty(n), np.empty(n)
        sid = m.site(self.site).id
        h = dt / substeps
        for i, T in enumerate(poses):
            self.frame_task.set_target(mink.SE3.from_matrix(T))
            for _ in range(substeps):
                vel = mink.solve_ik(
                    cfg,
                    tasks,
                    h,
                    "daqp",
                    damping=1e-4,
                    limits=self.limits,
                    constraints=self.constraints,
                )
                cfg.integrate_inplace(vel, h)
            out_q[i] = cfg.q[self.qadr]
            p = cfg.data.site_xpos[sid]
            R = cfg.data.site_xmat[sid].reshape(3, 3)
            e_pos[i] = np.linalg.norm(T[:3, 3] - p)
            e_rot[i] = rotation_angle(R.T @ T[:3, :3])
        return Tracked(out_q, e_pos, e_rot)


_TRACKERS: dict[tuple[str, str, str], Tracker] = {}


def track(robot: Robot, site: str, poses: np.ndarray, q0: np.ndarray, dt: float) -> Tracked:
    """Joint trajectory (n, 7) of ``site``'s arm following ``poses`` (n, 4, 4) every ``dt`` s in the robot's scene."""
    key = (robot.name, str(robot.scene_path), site)
    if key not in _TRACKERS:
        _TRACKERS[key] = Tracker(robot, site)
    return _TRACKERS[key].track(poses, q0, dt)
