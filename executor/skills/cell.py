"""The robot's means in the workcell, shared by every skill: the simulated world, its marker
tracker, one motion driver per arm, the learned primitives, and the motions skills compose.

A skill sees the world only as a real robot would: it commands its arms (executor.motion), reads
its own joint sensors (``Driver.gripper_pose``) and observes parts through the marker tracker.
The true poses of the simulator are for the step loop's report, never for a skill's decision.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping

import numpy as np

from domains.catalogue import Catalogue
from domains.errors import ExecutionError
from domains.se3 import FloatArray, inv_T, rot_z_T, rotation_angle, trans
from executor.arms import Coordinator, densify
from executor.grounding import GroundedStep
from executor.motion import Driver, JointLog, Limits, Outcome, Unreachable
from executor.reach import Need, Op, carry_need, model_for, op_needs, primitive_poses
from executor.report import Cause
from executor.sim.contacts import AssemblyPhysics, no_contact_pairs
from executor.sim.markers import MarkerNoise, MarkerTracker, PerceptionLost
from executor.sim.objects import Friction, ObjectModel, object_model
from executor.sim.scene import Setup
from executor.sim.world import World
from executor.skill_poses import mount_pose
from learning.primitives import Primitive
from robots import Robot

LOG = logging.getLogger("pad.executor")

#: The robot replays some primitives slower than the teacher showed them (its servos lag).
#: Poses of a primitive checked when choosing among anchors (besides the way there), the
#: clearance kept from the parts standing by, and how near (m) the step's part a part counts as
#: part of the work (the assembly it joins) rather than a bystander.
KEY_POSES = 8
BYSTANDER_CLEARANCE = 0.01
WORK_RADIUS = 0.12
SLOWDOWN = {"wrenching": 3.0, "screwing": 2.0, "inserting": 1.5, "aligning": 1.5}


class StepFailed(Exception):
    """A skill's attempt ended with a failure cause (the step loop reports it)."""

    def __init__(self, cause: Cause, detail: str) -> None:
        super().__init__(f"{cause}: {detail}")
        self.cause, self.detail = cause, detail


def upright(T_obs: FloatArray, T_nominal: FloatArray) -> FloatArray:
    """``T_obs`` with the tilt of ``T_nominal`` kept: only position and yaw (about the nominal z) observed."""
    R_rel = T_nominal[:3, :3].T @ T_obs[:3, :3]
    yaw = float(np.arctan2(R_rel[1, 0], R_rel[0, 0]))
    out = T_nominal @ rot_z_T(yaw)
    out[:3, 3] = T_obs[:3, 3]
    return out


class Cell:
    """A World with its assembly physics, a seeded marker tracker and a driver per arm."""

    def __init__(
        self,
        catalogue: Catalogue,
        setup: Setup,
        primitives: Mapping[str, Primitive],
        *,
        robot: Robot | None,
        seed: int = 0,
        noise: MarkerNoise | None = None,
        limits: Limits | None = None,
        friction: Friction | None = None,
        active_arm: str = "left",
    ) -> None:
        self.catalogue = catalogue
        self.objects: dict[str, ObjectModel] = {
            oid: object_model(catalogue.get(oid)) for oid in setup.placements
        }
        tools = [o for o, m in self.objects.items() if m.kind == "tool"]
        self.world = World(
            self.objects,
            setup.placements,
            robot=robot,
            fixed=setup.fixed,
            friction=friction,
            no_contact=no_contact_pairs(self.objects, tools),
        )
        self.setup = setup
        self.physics = AssemblyPhysics(self.world)
        self.rng = np.random.default_rng(seed)
        self.tracker = MarkerTracker(self.world, self.rng, noise)
        # glances at the parts standing by (Cell.bystanders) draw from their own seeded stream, so
        # the observations the work depends on stay the same draws
        self.glance = MarkerTracker(self.world, np.random.default_rng([seed, 24]), noise)
        # the closed loop's looks between steps (executor.observe) draw from a stream of their own too
        self.look = MarkerTracker(self.world, np.random.default_rng([seed, 22]), noise)
        self.primitives = primitives
        self.log = JointLog()
        self.drivers = {
            a: Driver(self.world, self.physics, a, limits=limits, log=self.log)
            for a in self.world.arms
        }
        for arm in self.world.arms:
            if arm != active_arm:
                self.world.park(arm)
        self.grasp_of: dict[str, FloatArray] = {}  # part -> nominal T_grasp_part of its grasp
        self.held_at: dict[str, FloatArray] = {}  # part -> T_grasp_part observed as it was grasped
        # with two arms, the idle one parks clear of the working one and every motion is checked
        self.coordinator: Coordinator | None = None
        if robot is not None and len(self.world.arms) > 1:
            self.coordinator = Coordinator(self.world, self.drivers)
            for drv in self.drivers.values():
                drv.guard = self.coordinator.check_motion
                drv.watch = self.coordinator.monitor

    # ---- motions ----------------------------------------------------------------------------
    def do(self, outcome: Outcome) -> None:
        """Raise StepFailed when a motion ended on a failure criterion."""
        if not outcome.ok:
            LOG.debug(
                "motion failed at t=%.2f: %s %s",
                self.world.data.time,
                outcome.cause,
                outcome.detail,
            )
            raise StepFailed(outcome.cause or Cause.TORQUE, outcome.detail)

    def safe_stop(self, arm: str) -> None:
        """Leave the simulator consistent after a failure: tools disengaged, the held part let go."""
        self.physics.disengage()
        if arm in self.world.grasped:
            self.world.release(arm)

    def make_room(self, st: GroundedStep) -> None:
        """Before a step: park the other arms clear of the configurations the step's arm will take
        (IK of the poses it needs where the parts are observed now, executor.reach)."""
        if self.coordinator is None:
            return
        predicted: list[FloatArray] = []
        robot = self.world.robot
        assert robot is not None
        if st.part is not None and st.frame is not None and st.goal is not None and st.action in self.primitives:
            model = model_for(robot)
            op = Op(st.index, st.text, st.action, st.part, st.tool, np.asarray(st.goal, dtype=float),
                    self.tracker.observe(st.part), self.observe_on_table(st.frame))
            for option in op_needs(op, self.catalogue, self.primitives).options:
                qs = [model.joints(st.arm, T) for T in option]
                predicted += [q for q in qs if q is not None]
        predicted.append(np.asarray(robot.arms[st.arm].home, dtype=float))
        self.do(self.coordinator.prepare(st.arm, predicted))

    def ready(self, arm: str) -> None:
        """Back to the arm's home joints (a joint-space move): every attempt starts from there."""
        robot = self.world.robot
        if robot is None:
            return
        drv = self.drivers[arm]
        home = np.array(robot.arms[arm].home)
        if np.abs(drv.q() - home).max() > 0.05:
            self.do(drv.move_joints(home, 1.0))

    def move(self, arm: str, T: FloatArray, duration: float) -> None:
        """A straight Cartesian move of the grasp centre to ``T`` in ``duration`` s."""
        self.do(self.drivers[arm].move_to(T, duration))

    def hold(self, arm: str, duration: float) -> None:
        """Keep the arm where it is for ``duration`` s (let things settle)."""
        self.do(self.drivers[arm].hold(duration))

    def lift(self, arm: str, dz: float, duration: float = 0.6) -> None:
        """Raise the grasp centre by ``dz`` m."""
        T = self.drivers[arm].gripper_pose()
        self.move(arm, trans(0, 0, dz) @ T, duration)

    def follow_primitive(
        self, arm: str, action: str, T_base_anchor: FloatArray, T_tcp_gripper: FloatArray
    ) -> FloatArray:
        """Generalise the primitive in the anchor frame (Eq. 25) and track it; returns the last gripper pose."""
        traj = self.primitives[action].generalize(T_base_anchor)
        poses = np.asarray(traj.poses) @ T_tcp_gripper
        drv = self.drivers[arm]
        # reach the primitive's start first (the demos started from random poses above the part)
        self.do(drv.move_to(poses[0], 1.2))
        self.do(drv.follow(np.asarray(traj.times) * SLOWDOWN.get(action, 1.0), poses))
        if LOG.isEnabledFor(logging.DEBUG):
            E = inv_T(poses[-1]) @ drv.gripper_pose()
            LOG.debug(
                "%s end: grasp centre off by %s mm, %.2f deg",
                action,
                np.round(E[:3, 3] * 1e3, 2),
                np.degrees(rotation_angle(E)),
            )
        return poses[-1]

    def roomiest(
        self,
        arm: str,
        action: str,
        anchors: list[FloatArray],
        T_tcp_gripper: FloatArray,
        keep_clear: Mapping[str, FloatArray] | None = None,
    ) -> FloatArray:
        """The anchor whose primitive starts and ends farthest inside the arm's joint limits, among
        those whose way there and primitive keep ``BYSTANDER_CLEARANCE`` from the objects of
        ``keep_clear`` (observed poses) when any does."""
        drv = self.drivers[arm]
        if self.world.robot is None:
            return anchors[0]
        best, best_key = anchors[0], (False, -np.inf)
        for A in anchors:
            traj = self.primitives[action].generalize(A)
            poses = np.asarray(traj.poses) @ T_tcp_gripper
            # the way there (as follow_primitive will move) and the primitive's key poses
            n = len(poses)
            # (more of them where there are parts standing by to keep clear of)
            every = max(1, n // KEY_POSES) if keep_clear else n
            keys = sorted({*range(0, n, every), n // 2, n - 1} - {0}) or [0]
            line = drv.line_poses(poses[0])
            try:
                qs = drv.solve_path(np.concatenate([line, poses[keys]]))
            except Unreachable:
                continue
            if any(drv.self_collides(q) for q in qs):
                continue
            # another side rather than moving the other arm: the way there and back kept clear
            if self.coordinator is not None and not self.coordinator.clear(arm, np.vstack([drv.q(), qs])):
                continue
            clear = True
            if keep_clear and self.coordinator is not None:
                near = self.coordinator.clearance.to_objects(arm, densify(np.vstack([drv.q(), qs])), keep_clear, 0.05)
                clear = near.distance >= BYSTANDER_CLEARANCE
            mid = len(line) + keys.index(n // 2) if n // 2 in keys else -1
            ends = qs[[len(line) - 1, mid, -1]]  # start, middle, end
            key = (clear, float(np.min(np.minimum(ends - drv.q_lo, drv.q_hi - ends))))
            if key > best_key:
                best, best_key = A, key
        return best

    def bystanders(self, st: GroundedStep) -> dict[str, FloatArray]:
        """Observed poses of the parts standing apart from the step's work (farther than
        ``WORK_RADIUS`` from its part, not held): what a tool's swing should not knock over."""
        if st.part is None:
            return {}
        here = self.glance.observe(st.part)[:3, 3]
        held = set(self.world.grasped.values())
        out = {}
        for oid, obj in self.objects.items():
            if obj.kind != "part" or oid in (st.part, st.frame) or oid in held or oid in self.world.fixed:
                continue
            try:
                T = self.glance.observe(oid, looks=1)
            except PerceptionLost:
                continue  # fallen over already: nothing left to keep standing
            if np.linalg.norm(T[:2, 3] - here[:2]) > WORK_RADIUS:
                out[oid] = T
        return out

    def can_follow(self, arm: str, action: str, anchor: FloatArray, T_tcp_gripper: FloatArray) -> bool:
        """Whether the arm reaches the primitive's start, middle and end at ``anchor`` (executor.reach)."""
        robot = self.world.robot
        if robot is None:
            return True
        need = Need("", "", (primitive_poses(self.primitives[action], anchor, T_tcp_gripper),))
        return model_for(robot).meets(arm, need) is None

    def can_carry(self, st: GroundedStep, T_part: FloatArray, G: FloatArray) -> bool:
        """Whether the arm can pick the step's part at ``T_part`` with grasp ``G`` and bring it to
        one copy of the goal, on the reference where the scene has it (the robot's prior)."""
        robot = self.world.robot
        if robot is None or st.part is None or st.frame is None or st.goal is None:
            return True
        T_frame = np.asarray(self.setup.placements[st.frame], dtype=float)
        op = Op(st.index, st.text, st.action, st.part, None, np.asarray(st.goal, dtype=float), T_part, T_frame)
        return model_for(robot).meets(st.arm, carry_need(op, self.catalogue.get(st.part),
                                                         self.primitives[st.action], [G])) is None

    # ---- what the robot knows ---------------------------------------------------------------
    def observe_on_table(self, oid: str) -> FloatArray:
        """A fixed object's observed pose, levelled: it lies flat on the table the robot knows."""
        T = self.tracker.observe(oid)
        if oid in self.world.fixed:
            T = upright(T, np.eye(4))
        return T

    def mount_pose(self, arm: str, tool: str) -> FloatArray | None:
        """T_gripper_tool of a mounted tool (None: the catalogue grasp); executor.skill_poses."""
        return mount_pose(self.catalogue.get(tool))

    def tcp(self, tool: str) -> FloatArray:
        """The tool's working frame with z along the approach (flipped if the catalogue's points back)."""
        tcp = self.objects[tool].tcp
        assert tcp is not None
        return np.asarray(tcp, dtype=float)

    def tool_tcp_gripper(self, arm: str, tool: str) -> FloatArray:
        """T_tcp_gripper of the tool mounted on ``arm`` (the mount is calibrated)."""
        T_gripper_tool = inv_T(self.drivers[arm].gripper_pose()) @ self.world.pose(tool)
        return inv_T(T_gripper_tool @ self.tcp(tool))

    def need_tool(self, st: GroundedStep) -> str:
        """The tool mounted on the step's arm; ExecutionError when it is not the step's tool."""
        tool = self.world.mounted.get(st.arm)
        if tool is None or (st.tool is not None and tool != st.tool):
            raise ExecutionError(
                f"step {st.index} {st.text}: {st.tool} is not mounted on the {st.arm} gripper"
            )
        return tool


#: A robot skill: one attempt at a plan step (raises StepFailed, Unreachable or PerceptionLost).
Skill = Callable[[Cell, GroundedStep], None]
