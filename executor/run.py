"""Executing a plan on the simulated robot: each step repeated until its postcondition S'i holds.

Per skill step (paper §5): observe the reference part through its marker (Eq. 26) -> generalise
the action's primitive in the anchor frame (Eq. 25) -> gripper poses via the tool or the part in
hand -> IK -> position commands -> MuJoCo. After each attempt the state is observed again and
compared with S'i modulo the part's symmetry. A step fails on excessive joint torque (paper's
criterion 1), on time-out (criterion 2: attempts or simulated time used up), on an unreachable
waypoint, an arm collision, or a lost marker; later steps then do not run.

Anchor frames per action (the teacher records the TCP in the acted-on part's goal frame):
inserting/aligning use the goal T_base_ref @ S'i; hammering strikes the bolt where it is now (the
paper's "pose with respect to the bolt"); wrenching and screwing turn the part from where it is
now by what remains to the goal (wrench) or by one half turn of the thread (screwdriver).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from domains.catalogue import Catalogue
from domains.errors import ExecutionError
from domains.state import AssemblyState
from executor import ik
from executor.contacts import AssemblyPhysics, no_contact_pairs, part_extent
from executor.frames import (
    FloatArray,
    angle_between,
    inv,
    rot_x,
    rot_z,
    trans,
    wrap,
    yaw_about,
)
from executor.grounding import GroundedStep
from executor.markers import MarkerNoise, MarkerTracker, PerceptionLost
from executor.motion import Driver, JointLog, Limits, Outcome, Unreachable
from executor.report import ExecutionReport, StepReport
from executor.world import Friction, ObjectModel, World, object_model
from learning.primitives import Primitive
from robots import Robot

LOG = logging.getLogger("pad.executor")

#: Carried parts: the TCP is the part's frame turned to point down (perception.sim.teacher).
T_PART_TCP = rot_x(np.pi)
#: Tools mounted along the wrist axis (their TCP straight ahead of the gripper): a screwdriver
#: turns with the last wrist joint, as in the paper's Fig. 27. Others use their catalogue grasp.
AXIAL_MOUNT = ("screwdriver",)
#: The robot replays some primitives slower than the teacher showed them (its servos lag).
SLOWDOWN = {"wrenching": 3.0, "screwing": 2.0, "inserting": 1.5, "aligning": 1.5}
#: Before releasing a carried part the robot corrects lateral errors larger than this (m), seen
#: by looking at the part against its reference (a visual servoing step).
CORRECT_TOL = 0.0008
#: A carried part whose goal leaves its tip above the hole is pressed this far (m) into it to
#: feel whether it is over the hole (the gripper goes down) or on the board (it stalls).
PROBE_BELOW = 0.004
#: ... and is taken to be over the hole when the gripper gets this close (m) to the pressed depth.
PROBE_BLOCKED = 0.0005
#: Tools are fixed this far (m) beyond the grasp centre: at the finger tips.
TOOL_GRIP_DEPTH = 0.03


@dataclass(frozen=True)
class Tolerances:
    """Postcondition check on the observed state, and success judged on the simulator's truth (mm, deg)."""

    observed_mm: float = 5.0
    observed_deg: float = 5.0
    true_mm: float = 8.0
    true_deg: float = 8.0


@dataclass(frozen=True)
class Budget:
    """Criterion 2: attempts per action and simulated seconds per step."""

    attempts: Mapping[str, int] = field(
        default_factory=lambda: {
            "inserting": 4,
            "aligning": 4,
            "hammering": 8,
            "wrenching": 4,
            "screwing": 12,
        }
    )
    seconds: float = 240.0


@dataclass(frozen=True)
class Setup:
    """The initial scene: model-frame poses (base frame) of every object; ``fixed`` ones never move."""

    placements: Mapping[str, FloatArray]
    fixed: tuple[str, ...] = ("baseboard",)
    rests: Mapping[str, FloatArray] = field(
        default_factory=dict
    )  # where the operator puts tools back


def upright(T_obs: FloatArray, T_nominal: FloatArray) -> FloatArray:
    """``T_obs`` with the tilt of ``T_nominal`` kept: only position and yaw (about the nominal z) observed."""
    R_rel = T_nominal[:3, :3].T @ T_obs[:3, :3]
    yaw = float(np.arctan2(R_rel[1, 0], R_rel[0, 0]))
    out = T_nominal @ rot_z(yaw)
    out[:3, 3] = T_obs[:3, 3]
    return out


class StepFailed(Exception):
    """A step ended with a failure cause (CONTRACTS.md §9)."""

    def __init__(self, cause: str, detail: str) -> None:
        super().__init__(f"{cause}: {detail}")
        self.cause, self.detail = cause, detail


class Executor:
    """Runs grounded plan steps on one World with a marker tracker and the learned primitives."""

    def __init__(
        self,
        catalogue: Catalogue,
        setup: Setup,
        primitives: Mapping[str, Primitive],
        *,
        robot: Robot | None,
        seed: int = 0,
        noise: MarkerNoise | None = None,
        tolerances: Tolerances | None = None,
        budget: Budget | None = None,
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
        self.primitives = primitives
        self.tol = tolerances or Tolerances()
        self.budget = budget or Budget()
        self.log = JointLog()
        self.drivers = {
            a: Driver(self.world, self.physics, a, limits=limits, log=self.log)
            for a in self.world.arms
        }
        for arm in self.world.arms:
            if arm != active_arm:
                self.world.park(arm)
        self._grasp_of: dict[str, FloatArray] = {}  # part -> nominal T_grasp_part of its grasp
        self.keyframes: list[tuple[str, float]] = []  # (label, sim time) for renders
        self.on_keyframe = None  # optional callback(label) set by renderers

    # ---- the loop ---------------------------------------------------------------------------
    def execute(self, steps: Sequence[GroundedStep]) -> ExecutionReport:
        """Run the steps in order; stop at the first failure."""
        wall0, sim0 = time.perf_counter(), self.world.data.time
        reports: list[StepReport] = []
        failure = None
        for st in steps:
            rep = self.run_step(st)
            reports.append(rep)
            if not rep.success:
                failure = {
                    "step": st.index,
                    "action": st.action,
                    "cause": rep.cause,
                    "detail": rep.detail,
                    "state": rep.state,
                }
                break
        wall = time.perf_counter() - wall0
        sim = float(self.world.data.time - sim0)
        return ExecutionReport(
            success=failure is None,
            steps=tuple(reports),
            failure=failure,
            sim_time_s=sim,
            wall_time_s=wall,
            real_time_factor=sim / wall if wall > 0 else 0.0,
        )

    def run_step(self, st: GroundedStep) -> StepReport:
        """One plan step with its repetitions; never raises for a physical failure."""
        t0 = self.world.data.time
        if st.action == "mount-tool":
            T = self._mount_pose(st.arm, st.tool or "")
            self.world.mount(st.arm, st.tool or "", T)
            return StepReport(st.index, st.text, st.action, attempts=1, success=True)
        if st.action == "unmount-tool":
            rest = self.setup.rests.get(
                st.tool or "", self.setup.placements.get(st.tool or "", np.eye(4))
            )
            self.world.unmount(st.arm, np.asarray(rest))
            return StepReport(st.index, st.text, st.action, attempts=1, success=True)
        if st.action not in self.primitives:
            return self._report(
                st, 0, "no-primitive", f"no learned primitive for '{st.action}'", t0
            )
        n_max = self.budget.attempts.get(st.action, 4)
        attempts = 0
        try:
            while True:
                if attempts >= n_max:
                    return self._report(
                        st,
                        attempts,
                        "timeout",
                        f"postcondition not reached in {attempts} attempts",
                        t0,
                    )
                if self.world.data.time - t0 > self.budget.seconds:
                    return self._report(
                        st,
                        attempts,
                        "timeout",
                        f"postcondition not reached in {self.budget.seconds:.0f} s",
                        t0,
                    )
                attempts += 1
                self._ready(st.arm)
                ACTIONS[st.action](self, st)
                self._keyframe(f"step{st.index}-{st.action}-{attempts}")
                err = self._observed_error(st)
                LOG.debug(
                    "step %d %s attempt %d: observed error %.1f mm %.1f deg; true %s",
                    st.index,
                    st.action,
                    attempts,
                    err[0],
                    err[1],
                    self._error(st, self._state(st, observed=False)),
                )
                if err[0] <= self.tol.observed_mm and err[1] <= self.tol.observed_deg:
                    break
        except StepFailed as f:
            self._safe_stop(st.arm)
            return self._report(st, attempts, f.cause, f.detail, t0)
        except Unreachable as u:
            self._safe_stop(st.arm)
            return self._report(st, attempts, "unreachable", str(u), t0)
        except PerceptionLost as p:
            self._safe_stop(st.arm)
            return self._report(st, attempts, "perception", str(p), t0)
        rep = self._report(st, attempts, None, "", t0)
        if not rep.success:  # the robot believed it done: the observation misled it
            return StepReport(
                **{
                    **rep.__dict__,
                    "cause": "perception",
                    "detail": "observed state within tolerance, true state not",
                }
            )
        return rep

    def place(self, part: str, frame: str, S: FloatArray) -> bool:
        """The operator puts ``part`` at state S (4x4, in ``frame``'s model frame) and lets it settle.

        For starting a step from the state an earlier step leaves; True when the part sits in a hole.
        """
        self.world.set_object_pose(part, self.world.pose(frame) @ np.asarray(S, dtype=float))
        seated = self.physics.try_seat(part) is not None
        self._do(self.drivers[self.world.arms[0]].hold(0.2))
        return seated

    def check_reachable(self, steps: Sequence[GroundedStep]) -> None:
        """Before anything moves: ExecutionError (bad input) when a step's part or goal is out of reach.

        Checks an overhead gripper pose above each part where it stands and above its goal.
        """
        if self.world.robot is None:
            return
        for st in steps:
            if st.part is None or st.frame is None or st.goal is None:
                continue
            drv = self.drivers[st.arm]
            spec = self.objects[st.part]
            G = spec.grasps[0] if spec.grasps else rot_x(np.pi)
            checks = {"goal": self.world.pose(st.frame) @ st.goal @ G}
            if st.action in ("inserting", "aligning"):
                checks["part"] = self.world.pose(st.part) @ G
            for what, T in checks.items():
                hover = trans(0, 0, 0.05) @ T
                assert self.world.robot is not None
                r = ik.solve(
                    self.world.robot,
                    drv.site,
                    hover @ drv.T_grasp_site,
                    q_seed=drv.q(),
                    tol_pos=1e-4,
                    tol_rot=1e-3,
                    timeout=0.5,
                )
                if not r.success:
                    where = np.round(hover[:3, 3], 3).tolist()
                    raise ExecutionError(
                        f"step {st.index} {st.text}: the {what} of {st.part} at {where} m is out of the "
                        f"{st.arm} arm's reach (IK {r.error_pos * 1e3:.0f} mm off)"
                    )

    # ---- observation ------------------------------------------------------------------------
    def _state(self, st: GroundedStep, observed: bool) -> FloatArray:
        assert st.part is not None and st.frame is not None
        if observed:
            return inv(self.tracker.observe(st.frame)) @ self.tracker.observe(st.part)
        return inv(self.world.pose(st.frame)) @ self.world.pose(st.part)

    def _error(self, st: GroundedStep, S: FloatArray) -> tuple[float, float]:
        assert st.part is not None and st.goal is not None
        sym = self.catalogue.get(st.part).symmetry
        return AssemblyState.from_matrix(S).error_to(AssemblyState.from_matrix(st.goal), sym)

    def _observed_error(self, st: GroundedStep) -> tuple[float, float]:
        return self._error(st, self._state(st, observed=True))

    def _report(
        self, st: GroundedStep, attempts: int, cause: str | None, detail: str, t0: float
    ) -> StepReport:
        S = self._state(st, observed=False)
        e_mm, e_deg = self._error(st, S)
        ok = cause is None and e_mm <= self.tol.true_mm and e_deg <= self.tol.true_deg
        state = AssemblyState.from_matrix(S)
        return StepReport(
            st.index,
            st.text,
            st.action,
            attempts=attempts,
            success=ok,
            cause=cause,
            detail=detail,
            error_mm=round(e_mm, 3),
            error_deg=round(e_deg, 3),
            state={
                "translation_mm": [round(v, 2) for v in state.translation_mm],
                "euler_deg": [round(v, 2) for v in state.euler_deg],
            },
            sim_time_s=round(float(self.world.data.time - t0), 3),
        )

    def _keyframe(self, label: str) -> None:
        self.keyframes.append((label, float(self.world.data.time)))
        if self.on_keyframe is not None:
            self.on_keyframe(label)

    # ---- motion helpers ---------------------------------------------------------------------
    def _do(self, outcome: Outcome) -> None:
        if not outcome.ok:
            LOG.debug(
                "motion failed at t=%.2f: %s %s",
                self.world.data.time,
                outcome.cause,
                outcome.detail,
            )
            raise StepFailed(outcome.cause or "torque", outcome.detail)

    def _safe_stop(self, arm: str) -> None:
        """Leave the simulator consistent after a failure: tools disengaged, the held part let go."""
        self.physics.disengage()
        if arm in self.world.grasped:
            self.world.release(arm)

    def _ready(self, arm: str) -> None:
        """Back to the arm's home joints (a joint-space move): every attempt starts from there."""
        robot = self.world.robot
        if robot is None:
            return
        drv = self.drivers[arm]
        home = np.array(robot.arms[arm].home)
        if np.abs(drv.q() - home).max() > 0.05:
            self._do(drv.move_joints(home, 1.0))

    def _move(self, arm: str, T: FloatArray, duration: float) -> None:
        self._do(self.drivers[arm].move_to(T, duration))

    def _lift(self, arm: str, dz: float, duration: float = 0.6) -> None:
        T = self.drivers[arm].gripper_pose()
        self._move(arm, trans(0, 0, dz) @ T, duration)

    def _follow_primitive(
        self, arm: str, action: str, T_base_anchor: FloatArray, T_tcp_gripper: FloatArray
    ) -> FloatArray:
        """Generalise the primitive in the anchor frame (Eq. 25) and track it; returns the last gripper pose."""
        traj = self.primitives[action].generalize(T_base_anchor)
        poses = np.asarray(traj.poses) @ T_tcp_gripper
        drv = self.drivers[arm]
        # reach the primitive's start first (the demos started from random poses above the part)
        self._do(drv.move_to(poses[0], 1.2))
        self._do(drv.follow(np.asarray(traj.times) * SLOWDOWN.get(action, 1.0), poses))
        if LOG.isEnabledFor(logging.DEBUG):
            E = inv(poses[-1]) @ drv.gripper_pose()
            LOG.debug(
                "%s end: grasp centre off by %s mm, %.2f deg",
                action,
                np.round(E[:3, 3] * 1e3, 2),
                np.degrees(np.arccos(np.clip((np.trace(E[:3, :3]) - 1) / 2, -1, 1))),
            )
        return poses[-1]

    def _roomiest(
        self, arm: str, action: str, anchors: list[FloatArray], T_tcp_gripper: FloatArray
    ) -> FloatArray:
        """The anchor whose primitive starts and ends farthest inside the arm's joint limits."""
        drv = self.drivers[arm]
        if self.world.robot is None:
            return anchors[0]
        best, best_margin = anchors[0], -np.inf
        for A in anchors:
            traj = self.primitives[action].generalize(A)
            poses = np.asarray(traj.poses) @ T_tcp_gripper
            # the way there (as _follow_primitive will move) and the primitive's key poses
            path = np.concatenate([drv.line_poses(poses[0]), poses[[len(poses) // 2, -1]]])
            try:
                qs = drv.solve_path(path)
            except Unreachable:
                continue
            if any(drv.self_collides(q) for q in qs):
                continue
            qs = qs[-3:]
            margin = float(np.min(np.minimum(qs - drv.q_lo, drv.q_hi - qs)))
            if margin > best_margin:
                best, best_margin = A, margin
        return best

    def _mount_pose(self, arm: str, tool: str) -> FloatArray | None:
        """T_gripper_tool of a mounted tool (None: the catalogue grasp)."""
        obj = self.objects[tool]
        if not obj.grasps:
            return None
        if tool not in AXIAL_MOUNT or obj.tcp is None:
            # held at the finger tips, so the long fingers stay clear of what the tool works on
            return trans(0, 0, TOOL_GRIP_DEPTH) @ inv(obj.grasps[0])
        tcp = self._tcp(tool)
        reach = float(np.linalg.norm(tcp[:3, 3] - obj.grasps[0][:3, 3]))
        return trans(0, 0, reach) @ inv(tcp)

    def _tcp(self, tool: str) -> FloatArray:
        """The tool's working frame with z along the approach (flipped if the catalogue's points back)."""
        tcp = self.objects[tool].tcp
        assert tcp is not None
        return np.asarray(tcp, dtype=float)

    def _tool_tcp_gripper(self, arm: str, tool: str) -> FloatArray:
        T_gripper_tool = inv(self.drivers[arm].gripper_pose()) @ self.world.pose(
            tool
        )  # the mount is calibrated
        return inv(T_gripper_tool @ self._tcp(tool))

    def _need_tool(self, st: GroundedStep) -> str:
        tool = self.world.mounted.get(st.arm)
        if tool is None or (st.tool is not None and tool != st.tool):
            raise ExecutionError(
                f"step {st.index} {st.text}: {st.tool} is not mounted on the {st.arm} gripper"
            )
        return tool

    # ---- actions ------------------------------------------------------------------------------
    def pick(self, arm: str, part: str) -> None:
        """Overhead grasp of a part where it is observed (paper's assumption)."""
        T_obs = self.tracker.observe(part)
        G = self._best_grasp(arm, part, T_obs)
        T_grasp = T_obs @ G
        self._move(arm, trans(0, 0, 0.08) @ T_grasp, 1.5)
        self._move(arm, T_grasp, 0.8)
        self._do(self.drivers[arm].hold(0.1))
        self.world.grasp(arm, part)
        self._grasp_of[part] = inv(G)
        LOG.debug(
            "grasped %s at t=%.2f: grasp centre off by %s mm",
            part,
            self.world.data.time,
            np.round(
                (inv(self.world.pose(part) @ G) @ self.drivers[arm].gripper_pose())[:3, 3] * 1000, 1
            ),
        )
        self._lift(arm, 0.10, 0.8)

    def _observe_on_table(self, oid: str) -> FloatArray:
        """A fixed object's observed pose, levelled: it lies flat on the table the robot knows."""
        T = self.tracker.observe(oid)
        if oid in self.world.fixed:
            T = upright(T, np.eye(4))
        return T

    def _best_grasp(self, arm: str, part: str, T_obs: FloatArray) -> FloatArray:
        """The grasp (modulo the part's symmetry) needing the least wrist turn from the current gripper."""
        spec = self.catalogue.get(part)
        G0 = self.objects[part].grasps[0] if self.objects[part].grasps else rot_x(np.pi)
        here = self.drivers[arm].gripper_pose()
        best, best_turn = G0, np.inf
        for Rg in list(spec.symmetry.rotations()) + [rot_z(np.pi) @ np.eye(4)]:
            G = np.asarray(Rg) @ G0
            turn = abs(yaw_about(inv(here) @ (T_obs @ G)))
            if turn < best_turn:
                best, best_turn = G, turn
        return best

    def carry(self, st: GroundedStep) -> None:
        """inserting / aligning: pick the part, bring it to S'i on the reference, search, release."""
        assert st.part is not None and st.frame is not None and st.goal is not None
        arm, part = st.arm, st.part
        if self.world.grasped.get(arm) != part:
            if arm in self.world.grasped:
                self.world.release(arm)
            self.pick(arm, part)
        # the part in hand: where the marker says, but upright in the gripper (an overhead grasp
        # of a part standing upright: only its position and yaw in the hand are uncertain)
        T_grip_part = upright(
            inv(self.drivers[arm].gripper_pose()) @ self.tracker.observe(part), self._grasp_of[part]
        )
        T_tcp_gripper = inv(T_grip_part @ T_PART_TCP)
        # a symmetric part may end in any of its symmetric poses: take the one nearest the wrist
        T_ref = self._observe_on_table(st.frame)
        here = self.drivers[arm].gripper_pose()
        goals = [st.goal @ np.asarray(G) for G in self.catalogue.get(part).symmetry.rotations()]
        goal = min(
            goals, key=lambda S: angle_between(here[:3, :3], (T_ref @ S @ inv(T_grip_part))[:3, :3])
        )
        anchor = T_ref @ goal
        if LOG.isEnabledFor(logging.DEBUG):
            true_gp = inv(self.drivers[arm].gripper_pose()) @ self.world.pose(part)
            LOG.debug(
                "in-hand error %s mm; %s frame error %s mm",
                np.round((true_gp[:3, 3] - T_grip_part[:3, 3]) * 1e3, 2),
                st.frame,
                np.round(((inv(self.world.pose(st.frame)) @ T_ref)[:3, 3]) * 1e3, 2),
            )
        T_end = self._follow_primitive(arm, st.action, anchor, T_tcp_gripper)
        LOG.debug(
            "carry end: gripper %s, commanded %s",
            self.drivers[arm].gripper_pose()[:3, 3],
            T_end[:3, 3],
        )
        probe = self._probe_depth(st, goal) if st.action == "inserting" else 0.0
        if probe > 0.0:
            # the goal leaves the tip above the hole (a screw through a nut): press it on into the
            # hole, searching where the board stops it, then back up to S'i; the contact found it
            # better than the marker can, so no visual correction follows
            T_probe = trans(0, 0, -probe) @ T_end
            lag = self.drivers[arm].gripper_pose()[:3, 3] - T_end[:3, 3]  # the servo's, in free air
            self._move(arm, T_probe, 0.5)
            # in the hole the gripper sags below its command; on the board it stalls above it
            found = self._search(arm, T_probe, blocked=PROBE_BLOCKED)
            LOG.debug("probe %.1f mm: %s", probe * 1e3, found is not None)
            if found is not None:
                self._move(arm, trans(0, 0, probe) @ self._centre(arm, found, lag), 0.5)
            else:
                self._move(arm, T_end, 0.5)
                self._correct(st, arm, T_ref, goal)
        else:
            if st.action == "inserting":
                self._search(arm, T_end)
            self._correct(st, arm, T_ref, goal)
        self._do(self.drivers[arm].hold(0.15))
        self.world.release(arm)
        self.physics.try_seat(part)
        self._do(self.drivers[arm].hold(0.1))
        self._lift(arm, 0.08)

    def _correct(
        self, st: GroundedStep, arm: str, T_ref: FloatArray, goal: FloatArray, rounds: int = 2
    ) -> None:
        """Before letting go: look at the part in hand against the reference, shift by the lateral error."""
        assert st.part is not None
        for _ in range(rounds):
            S_obs = inv(T_ref) @ self.tracker.observe(st.part)
            d_ref = np.array([goal[0, 3] - S_obs[0, 3], goal[1, 3] - S_obs[1, 3], 0.0])
            if np.linalg.norm(d_ref) <= CORRECT_TOL:
                return
            d = T_ref[:3, :3] @ d_ref
            self._move(arm, trans(*d) @ self.drivers[arm].gripper_pose(), 0.4)
            self._do(self.drivers[arm].hold(0.1))

    def _probe_depth(self, st: GroundedStep, goal: FloatArray) -> float:
        """How far (m) to press the part below S'i so its tip enters the hole it stands over (0: it does at S'i)."""
        assert st.part is not None and st.frame is not None
        lo, _, _ = part_extent(self.world, st.part)
        for s in self.world.sockets:
            if s.owner != st.frame:
                continue
            T = inv(s.T_owner_mouth) @ goal
            if np.hypot(T[0, 3], T[1, 3]) > s.radius:
                continue
            bottom = float(T[2, 3] + lo * T[2, 2])
            return bottom + PROBE_BELOW if bottom > -PROBE_BELOW else 0.0
        return 0.0

    def _centre(self, arm: str, T: FloatArray, lag: FloatArray, reach: float = 0.002) -> FloatArray:
        """With the tip in a hole at commanded pose T: feel its walls along x and y, return T moved to mid-way.

        Proprioception: where the gripper stops when pushed ``reach`` (m) sideways each way; ``lag``
        (3,) is the gripper's offset from its command in free air (m).
        """
        drv = self.drivers[arm]
        shift = np.zeros(3)
        for axis in (0, 1):
            stops = []
            for sign in (1.0, -1.0):
                d = np.zeros(3)
                d[axis] = sign * reach
                self._move(arm, trans(*d) @ T, 0.3)
                self._do(drv.hold(0.1))
                stops.append(drv.gripper_pose()[axis, 3])
            self._move(arm, T, 0.2)
            shift[axis] = 0.5 * (stops[0] + stops[1]) - T[axis, 3] - lag[axis]
        LOG.debug("centred in the hole by %s mm", np.round(shift * 1e3, 2))
        return trans(*shift) @ T

    def _search(
        self, arm: str, T_end: FloatArray, blocked: float = 0.002, points: int = 30
    ) -> FloatArray | None:
        """Spiral search when the part stops above its goal depth (proprioception: the gripper height).

        Returns the commanded gripper pose where the part went down (None: not found).
        """
        drv = self.drivers[arm]
        if drv.gripper_pose()[2, 3] - T_end[2, 3] <= blocked:
            return T_end
        golden = np.pi * (3.0 - np.sqrt(5.0))
        for k in range(1, points + 1):
            r = 0.0007 * np.sqrt(k)
            off = trans(r * np.cos(k * golden), r * np.sin(k * golden), 0.0)
            T = off @ T_end
            self._move(arm, trans(0, 0, 0.004) @ T, 0.25)
            self._move(arm, trans(0, 0, -0.002) @ T, 0.3)
            if drv.gripper_pose()[2, 3] - T_end[2, 3] <= blocked:
                return T
        return None

    def hammer(self, st: GroundedStep) -> None:
        """hammering: strikes on the bolt's head where it is observed now."""
        assert st.part is not None
        tool = self._need_tool(st)
        T_part = self.tracker.observe(st.part)
        # the hammer may come from any side of the bolt (the demos' loose yaw): take the side
        # where the arm has most room
        T_tcp_gripper = self._tool_tcp_gripper(st.arm, tool)
        options = [T_part @ rot_z(k * np.pi / 4) for k in range(8)]
        anchor = self._roomiest(st.arm, st.action, options, T_tcp_gripper)
        self._follow_primitive(st.arm, st.action, anchor, T_tcp_gripper)
        self._lift(st.arm, 0.05)

    def turn(self, st: GroundedStep) -> None:
        """wrenching / screwing: engage the head where it is, turn, let go."""
        assert st.part is not None and st.goal is not None and st.frame is not None
        tool = self._need_tool(st)
        self.physics.targets[tool] = st.part
        T_part = self.tracker.observe(st.part)
        if st.action == "wrenching":
            S_obs = inv(self.tracker.observe(st.frame)) @ T_part
            remaining = yaw_about(inv(S_obs) @ st.goal)
            anchor = T_part @ rot_z(remaining)
        else:
            # the teacher's half turn starts 90 deg before the goal frame and half a pitch above it;
            # the slot repeats every 180 deg: start on whichever copy keeps the wrist in range
            # the turn left to the goal: whole half turns from the depth, the fine angle from
            # the slot's observed yaw; the last attempt turns only what remains (the blade comes
            # down off the slot and engages part-way through the primitive's half turn)
            pitch = float(self.catalogue.get(st.part).thread_pitch or 0.0)
            S_obs = inv(self._observe_on_table(st.frame)) @ T_part
            coarse = 2 * np.pi * (S_obs[2, 3] - st.goal[2, 3]) / pitch if pitch > 0 else np.pi
            fine = wrap(yaw_about(inv(S_obs) @ st.goal), np.pi)
            left = float(np.clip(round((coarse - fine) / np.pi) * np.pi + fine, 0.0, np.pi))
            advance = pitch / 2.0 * left / np.pi
            options = [
                T_part @ trans(0, 0, -advance) @ rot_z(left - np.pi / 2 + k * np.pi) for k in (0, 1)
            ]
            anchor = self._roomiest(
                st.arm, st.action, options, self._tool_tcp_gripper(st.arm, tool)
            )
        self._follow_primitive(st.arm, st.action, anchor, self._tool_tcp_gripper(st.arm, tool))
        self._do(self.drivers[st.arm].hold(0.1))
        self.physics.disengage(tool)
        self.physics.suspended.add(tool)
        try:
            self._lift(st.arm, 0.05)
        finally:
            self.physics.suspended.discard(tool)


#: Robot skill per action (a registry: add an action by adding its handler).
ACTIONS = {
    "inserting": Executor.carry,
    "aligning": Executor.carry,
    "hammering": Executor.hammer,
    "wrenching": Executor.turn,
    "screwing": Executor.turn,
}
