"""Moving an arm along gripper poses: IK per waypoint -> joint position commands at 100 Hz -> MuJoCo.

While it moves, the arm feels for resistance: a joint loaded to ``Limits.contact_share`` of its
torque limit means it has met something (ordinary motions, hammer blows included, stay far below),
and the motion stops there, the arm yielding to where it is, instead of pressing on towards its
command. The paper's failure criterion 1 (a joint at its torque limit for a while) is watched
for what yielding does not relieve, as are collisions of the arm's links. Every control tick
gives the assembly physics (executor.sim.contacts) a chance to engage tools. Joint positions are
logged at the control rate for ``--export``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np
from scipy.interpolate import CubicSpline

from domains.se3 import FloatArray, inv_T
from executor import ik
from executor.reach import model_for
from executor.report import Cause
from executor.sim.contacts import AssemblyPhysics, arm_contact_force
from executor.sim.world import World

CONTROL_HZ = 100.0
LOG = logging.getLogger("pad.executor")


#: A joint change (rad) between neighbouring waypoints that means IK switched branches.
JUMP = 0.3


def _blend(T0: FloatArray, T1: FloatArray, a: float) -> FloatArray:
    """Pose a of the way from T0 to T1 (position lerp, rotation slerp)."""
    from scipy.spatial.transform import Rotation, Slerp

    R = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([T0[:3, :3], T1[:3, :3]])))(
        [a]
    ).as_matrix()[0]
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = (1 - a) * T0[:3, 3] + a * T1[:3, 3]
    return T


class Unreachable(Exception):
    """IK found no solution for a waypoint (cause ``unreachable``)."""


@dataclass(frozen=True)
class Limits:
    """Failure thresholds: torque share of the actuator limit and how long (s), arm contact force
    (N); the contact a motion stops at: torque share and how long (s)."""

    torque_share: float = 0.95
    torque_hold: float = 0.25
    # a free motion loads no joint beyond 25 % of its limit (a demo's motions and strikes,
    # measured); pressing into a surface ramps past this within a few ticks
    contact_share: float = 0.5
    contact_hold: float = 0.05
    collision_force: float = 40.0
    ik_tol_pos: float = (
        2e-4  # m: a waypoint closer than this is reached (the servo is coarser anyway)
    )
    ik_tol_rot: float = 2e-3  # rad
    ik_timeout: float = (
        0.3  # s per waypoint: generous, so a wall-clock budget never decides the answer
    )
    speed_share: float = 0.8  # of the joint velocity limits

    def __post_init__(self) -> None:
        for name in ("torque_share", "torque_hold", "contact_share", "contact_hold"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be positive, got {getattr(self, name)}")


@dataclass(frozen=True)
class Outcome:
    """How a motion ended: ok (``contact``: stopped early where the arm met resistance), or the
    failure cause (torque / collision) with a detail."""

    ok: bool
    cause: Cause | None = None
    detail: str = ""
    contact: bool = False


@dataclass
class JointLog:
    """Joint positions per arm at the control rate (for --export)."""

    t: list[float] = field(default_factory=list)
    q: dict[str, list[FloatArray]] = field(default_factory=dict)


class Driver:
    """Drives one arm of a World (the real robot, or the stand-in hand of a robot-less world)."""

    def __init__(
        self,
        world: World,
        physics: AssemblyPhysics,
        arm: str,
        *,
        limits: Limits | None = None,
        log: JointLog | None = None,
    ) -> None:
        self.world, self.physics, self.arm = world, physics, arm
        self.limits = limits or Limits()
        self.log = log if log is not None else JointLog()
        self.site = world.gripper_site(arm)
        # commands are poses of the grasp centre; IK is asked for the gripper site
        self.T_grasp_site = inv_T(world.grasp_frame(arm)) @ world.site_pose(self.site)
        m = world.model
        self.sim_time = 0.0
        self.on_tick: Callable[[], Any] | None = None  # e.g. an interactive viewer's sync
        # two-arm coordination (executor.arms): a motion's joint waypoints are checked before it
        # runs, and every control tick may stop it (an arm-arm contact)
        self.guard: Callable[[str, FloatArray], Outcome] | None = None
        self.watch: Callable[[], Outcome] | None = None
        self._log_adr: dict[str, list[int]] | None = None  # arm -> qpos addresses of its joints
        self.contacts = 0  # motions stopped where the arm met resistance
        self._contact_detail = ""
        self._substeps = max(1, int(round(1.0 / (CONTROL_HZ * m.opt.timestep))))
        robot = world.robot
        if robot is not None:
            joints = robot.arms[arm].joints
            self.qadr = np.array([m.joint(j).qposadr[0] for j in joints])
            self.act = np.array([m.actuator(j).id for j in joints])
            self.force_limit = np.abs(m.actuator_forcerange[self.act]).max(axis=1)
            kp = m.actuator_gainprm[self.act, 0]
            self.lag = np.where(
                kp > 0, -m.actuator_biasprm[self.act, 2] / np.maximum(kp, 1e-9), 0.0
            )
            lo, hi = m.jnt_range[[m.joint(j).id for j in joints]].T
            self.q_lo, self.q_hi = lo, hi
            vmax = []
            for j in joints:
                nid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, f"max_velocity/{j}")
                vmax.append(float(m.numeric_data[m.numeric_adr[nid]]) if nid >= 0 else 1.5)
            self.vmax = np.array(vmax)

    # ---- proprioception -------------------------------------------------------------------
    def gripper_pose(self) -> FloatArray:
        """The grasp-centre pose the robot knows from its own joint sensors (forward kinematics)."""
        return self.world.grasp_frame(self.arm)

    def q(self) -> FloatArray:
        """Measured arm joints (rad)."""
        if self.world.robot is None:
            return np.zeros(0)
        return np.array(self.world.data.qpos[self.qadr])

    # ---- planning ---------------------------------------------------------------------------
    def _ik(self, T: FloatArray, q_seed: FloatArray) -> ik.IKResult:
        robot = self.world.robot
        assert robot is not None
        L = self.limits
        return ik.solve(
            robot,
            self.site,
            T @ self.T_grasp_site,
            q_seed=q_seed,
            tol_pos=L.ik_tol_pos,
            tol_rot=L.ik_tol_rot,
            timeout=L.ik_timeout,
        )

    def solve_path(self, poses: FloatArray) -> FloatArray:
        """Joint waypoints (n,7) for gripper poses (n,4,4), each seeded from the previous; Unreachable if one fails.

        A solution far from its seed (another IK branch) is replaced by one reached through
        intermediate poses, so the arm does not swing through itself between waypoints.
        """
        q = self.q()
        T_prev = self.gripper_pose()
        out = []
        for i, T in enumerate(poses):
            r = self._ik(T, q)
            if r.success and np.abs(np.asarray(r.q) - q).max() > JUMP:
                qc, ok = q, True
                for a in np.linspace(0.0, 1.0, 6)[1:]:
                    Ta = _blend(T_prev, T, float(a))
                    rc = self._ik(Ta, qc)
                    if not rc.success:
                        ok = False
                        break
                    qc = np.asarray(rc.q)
                if ok and np.abs(qc - q).max() < np.abs(np.asarray(r.q) - q).max():
                    r = ik.IKResult(qc, True, r.iterations, r.error_pos, r.error_rot)
            if not r.success:
                raise Unreachable(
                    f"waypoint {i + 1}/{len(poses)}: no IK solution "
                    f"({r.error_pos * 1000:.1f} mm, {np.rad2deg(r.error_rot):.1f} deg off)"
                )
            r = self._clear_of_body(T, r, q)
            if np.abs(np.asarray(r.q) - q).max() > JUMP:
                LOG.debug(
                    "IK jump at waypoint %d: %.2f rad", i, float(np.abs(np.asarray(r.q) - q).max())
                )
            q = np.asarray(r.q)
            T_prev = T
            out.append(q)
        return np.array(out)

    def _clear_of_body(self, T: FloatArray, r: ik.IKResult, seed: FloatArray) -> ik.IKResult:
        """``r``, or when its joints put the arm into the robot's torso or head, the solution
        executor.reach found clear of them for the same pose (if any)."""
        robot = self.world.robot
        assert robot is not None
        model = model_for(robot)
        if not model.body_hit(self.arm, np.asarray(r.q)):
            return r
        q = model.joints_near(self.arm, T, seed)  # the seed's branch first: no swing between waypoints
        if q is None:
            q = model.joints(self.arm, T)
        if q is None:
            return r
        LOG.debug("IK solution through the robot's body replaced by a clear one")
        return ik.IKResult(np.asarray(q), True, r.iterations, r.error_pos, r.error_rot)

    def self_collides(self, q: FloatArray) -> bool:
        """Whether the arm at joints ``q`` (rad) touches the torso or the other arm (a scratch copy of the state)."""
        if self.world.robot is None:
            return False
        m = self.world.model
        if not hasattr(self, "_scratch"):
            self._scratch = mujoco.MjData(m)
        d = self._scratch
        d.qpos[:] = self.world.data.qpos
        d.qpos[self.qadr] = q
        mujoco.mj_forward(m, d)
        bit = 2 if self.arm == "left" else 4
        for i in range(d.ncon):
            c = d.contact[i]
            t1, t2 = int(m.geom_contype[c.geom1]), int(m.geom_contype[c.geom2])
            if c.dist < 0 and ((t1 == bit) != (t2 == bit)):
                other = c.geom2 if t1 == bit else c.geom1
                name = m.body(m.geom_bodyid[other]).name
                if name not in self.world.objects and name != "table":
                    return True
        return False

    # ---- execution --------------------------------------------------------------------------
    def follow(self, times: FloatArray, poses: FloatArray) -> Outcome:
        """Track gripper poses (n,4,4) at times (n,) s from now; stops on a failure criterion."""
        if self.world.robot is None:
            return self._follow_standin(times, poses)
        qs = self.solve_path(poses)
        q_now = self.q()
        knots_q = np.vstack([q_now, qs])
        if self.guard is not None:
            verdict = self.guard(self.arm, knots_q)
            if not verdict.ok:
                return verdict
        dts = np.diff(np.concatenate([[0.0], np.asarray(times, dtype=float) - float(times[0])]))
        dts[0] = max(dts[0], 0.05)
        # slow down segments that would exceed the joint speed limits
        need = np.abs(np.diff(knots_q, axis=0)) / (self.limits.speed_share * self.vmax)
        dts = np.maximum(dts, need.max(axis=1))
        knot_t = np.concatenate([[0.0], np.cumsum(dts)])
        n_ticks = int(np.ceil(knot_t[-1] * CONTROL_HZ)) + 1
        # a C2 joint path through the IK waypoints, at rest at both ends
        path = CubicSpline(knot_t, knots_q, axis=0, bc_type="clamped")
        # every tick's set point in one evaluation (the same numbers as one call per tick)
        ts = np.minimum(np.arange(1, n_ticks + 1) / CONTROL_HZ, knot_t[-1])
        # velocity feed-forward through the set point: a position servo kp (q* - q) - kv dq
        # lags a ramp by kv/kp * dq, so the set point leads by that much
        cmds = path(ts) + self.lag * path.derivative()(ts)
        for cmd in cmds:
            out = self._tick(cmd)
            if not out.ok or out.contact:
                return out
        return Outcome(True)

    def move_joints(self, q_goal: FloatArray, duration: float) -> Outcome:
        """A joint-space move to ``q_goal`` (rad) in at least ``duration`` s (slower if speed-limited)."""
        if self.world.robot is None:
            return Outcome(True)
        q0 = self.q()
        if self.guard is not None:
            verdict = self.guard(self.arm, q0 + np.linspace(0.0, 1.0, 13)[:, None] * (q_goal - q0))
            if not verdict.ok:
                return verdict
        need = float((np.abs(q_goal - q0) / (self.limits.speed_share * self.vmax)).max())
        T = max(duration, 1.5 * need, 0.05)
        n = int(np.ceil(T * CONTROL_HZ))
        for k in range(1, n + 1):
            s = k / n
            b = 10 * s**3 - 15 * s**4 + 6 * s**5
            out = self._tick(q0 + b * (q_goal - q0))
            if not out.ok or out.contact:
                return out
        return Outcome(True)

    def hold(self, duration: float) -> Outcome:
        """Keep the current command for ``duration`` s (let things settle)."""
        if self.world.robot is None:
            for _ in range(int(duration * CONTROL_HZ)):
                self._step()
            return Outcome(True)
        cmd = np.array(self.world.data.ctrl[self.act])
        for _ in range(int(duration * CONTROL_HZ)):
            out = self._tick(cmd)
            if not out.ok:
                return out
            if out.contact:  # yielded: hold where the arm is now
                cmd = np.array(self.world.data.ctrl[self.act])
        return Outcome(True)

    def move_to(self, T_goal: FloatArray, duration: float, n: int = 10) -> Outcome:
        """A straight Cartesian move of the gripper (position lerp, orientation slerp) in ``duration`` s."""

        s = np.linspace(0.0, 1.0, n + 1)[1:]
        return self.follow(s * duration, self.line_poses(T_goal, n))

    def line_poses(self, T_goal: FloatArray, n: int = 10) -> FloatArray:
        """``n`` poses (n,4,4) of a minimum-jerk straight move from the gripper's pose to ``T_goal``."""
        from scipy.spatial.transform import Rotation, Slerp

        T0 = self.gripper_pose()
        s = np.linspace(0.0, 1.0, n + 1)[1:]
        b = 10 * s**3 - 15 * s**4 + 6 * s**5
        rots = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([T0[:3, :3], T_goal[:3, :3]])))(
            b
        ).as_matrix()
        poses = np.tile(np.eye(4), (n, 1, 1))
        poses[:, :3, :3] = rots
        poses[:, :3, 3] = T0[:3, 3] + b[:, None] * (T_goal[:3, 3] - T0[:3, 3])
        return poses

    def _tick(self, cmd: FloatArray) -> Outcome:
        d = self.world.data
        d.ctrl[self.act] = np.clip(cmd, self.q_lo, self.q_hi)
        self._step()
        force = np.abs(d.actuator_force[self.act])
        over = force >= self.limits.torque_share * self.force_limit
        self._over = np.where(
            over, getattr(self, "_over", np.zeros(len(force))) + 1.0 / CONTROL_HZ, 0.0
        )
        if (self._over >= self.limits.torque_hold).any() and LOG.isEnabledFor(logging.DEBUG):
            m = self.world.model
            for i in range(d.ncon):
                c = d.contact[i]
                LOG.debug(
                    "  contact %s / %s dist %.4f",
                    m.body(m.geom_bodyid[c.geom1]).name,
                    m.body(m.geom_bodyid[c.geom2]).name,
                    c.dist,
                )
        if (self._over >= self.limits.torque_hold).any():
            j = int(np.argmax(self._over))
            name = self.world.robot.arms[self.arm].joints[j] if self.world.robot else str(j)
            return Outcome(
                False,
                Cause.TORQUE,
                f"joint {name} at {force[j]:.1f} N m (limit {self.force_limit[j]:.0f})",
            )
        if self._met_resistance(force):
            return Outcome(True, contact=True, detail=self._contact_detail)
        f, what = arm_contact_force(self.world, self.arm)
        if f > self.limits.collision_force:
            return Outcome(False, Cause.COLLISION, f"arm link contact force {f:.0f} N ({what})")
        if self.watch is not None:
            return self.watch()
        return Outcome(True)

    def _met_resistance(self, force: FloatArray) -> bool:
        """Whether a joint has been loaded to the contact share long enough; if so, yield: command
        the joints where they are, so the arm stops pressing (the motion ends here)."""
        L = self.limits
        loaded = force >= L.contact_share * self.force_limit
        self._loaded = np.where(loaded, getattr(self, "_loaded", np.zeros(len(force))) + 1.0 / CONTROL_HZ, 0.0)
        if not (self._loaded >= L.contact_hold).any():
            return False
        j = int(np.argmax(self._loaded))
        robot = self.world.robot
        name = robot.arms[self.arm].joints[j] if robot is not None else str(j)
        self._contact_detail = f"stopped on contact: joint {name} at {force[j]:.1f} N m"
        self._loaded = np.zeros(len(force))
        self.world.data.ctrl[self.act] = np.clip(self.q(), self.q_lo, self.q_hi)
        self.contacts += 1
        LOG.debug("t=%.2f %s arm %s", self.world.data.time, self.arm, self._contact_detail)
        return True

    def _step(self) -> None:
        m, d = self.world.model, self.world.data
        mujoco.mj_step(m, d, nstep=self._substeps)
        self.sim_time += self._substeps * m.opt.timestep
        self.physics.update()
        self._record()
        if self.on_tick is not None:
            self.on_tick()

    def _record(self) -> None:
        robot = self.world.robot
        self.log.t.append(float(self.world.data.time))
        if robot is None:
            return
        if self._log_adr is None:  # looked up once: this runs every control tick
            m = self.world.model
            self._log_adr = {name: [m.joint(j).qposadr[0] for j in arm.joints] for name, arm in robot.arms.items()}
        qpos = self.world.data.qpos
        for name, adr in self._log_adr.items():
            self.log.q.setdefault(name, []).append(np.array(qpos[adr]))

    def _follow_standin(self, times: FloatArray, poses: FloatArray) -> Outcome:
        from scipy.spatial.transform import Rotation, Slerp

        t = np.asarray(times, dtype=float) - float(times[0])
        t = np.concatenate([[0.0], t + 0.05])
        T0 = self.gripper_pose()
        P = np.vstack([T0[:3, 3], poses[:, :3, 3]])
        R = Rotation.from_matrix(np.concatenate([T0[None, :3, :3], poses[:, :3, :3]]))
        slerp = Slerp(t, R)
        for k in range(1, int(np.ceil(t[-1] * CONTROL_HZ)) + 1):
            tk = min(k / CONTROL_HZ, t[-1])
            T = np.eye(4)
            T[:3, :3] = slerp(tk).as_matrix()
            T[:3, 3] = [np.interp(tk, t, P[:, j]) for j in range(3)]
            self.world.drive_standin(self.arm, T @ self.T_grasp_site)
            self._step()
        return Outcome(True)
