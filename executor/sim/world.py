"""The simulated workcell: the robot's scene plus parts and tools added at run time with MjSpec.

Every object is a body built from its catalogue geometry (executor.sim.geometry: holes as compound
geoms). Movable objects have a free joint. Each hole of a fixed object becomes a *socket*: a
mouth frame with carrier bodies on a slide joint (along the hole axis) and a hinge (about it),
both with friction loss, to which a part is welded once it sits in the hole (executor.sim.contacts).
Grasps and tool mounts are welds to the gripper body, switched on and off at run time.
Without a robot a stand-in hand (a free body pulled by a mocap target) takes its place, for tests.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import mujoco
import numpy as np

from domains.errors import EngineError, ExecutionError
from domains.se3 import FloatArray, inv_T
from executor.sim.build import (
    CARRIERS_PER_SOCKET,
    SpecBuilder,
    hand_root,
    mj_quat,
    subtree_from,
)
from executor.sim.objects import Friction, ObjectModel, sockets_of
from robots import Robot


class World:
    """A compiled MuJoCo workcell with the given objects at their initial poses (base frame)."""

    def __init__(
        self,
        objects: Mapping[str, ObjectModel],
        placements: Mapping[str, FloatArray],
        *,
        robot: Robot | None = None,
        fixed: Sequence[str] = ("baseboard",),
        friction: Friction | None = None,
        timestep: float = 0.002,
        no_contact: Sequence[tuple[str, str]] = (),
    ) -> None:
        unknown = sorted(set(placements) - set(objects))
        if unknown:
            raise ExecutionError(
                f"no catalogue entry for {', '.join(unknown)}; known: {', '.join(sorted(objects))}"
            )
        self.objects = {k: objects[k] for k in placements}
        self.robot = robot
        self.friction = friction or Friction()
        self.fixed = tuple(f for f in fixed if f in placements)
        self.arms = tuple(robot.arms) if robot is not None else ("left",)
        self.no_contact = [(a, b) for a, b in no_contact if a in self.objects and b in self.objects]
        self.sockets = [s for f in self.fixed for s in sockets_of(self.objects[f])]
        build = SpecBuilder(
            self.objects, robot, self.fixed, self.friction, self.sockets, self.arms, self.no_contact
        )
        spec = build.spec(timestep)
        build.add_objects(spec, placements)
        build.add_equalities(spec)
        try:
            self.model = spec.compile()
        except Exception as err:  # MuJoCo raises ValueError with its compiler message
            raise EngineError(f"MuJoCo could not compile the workcell: {err}") from err
        build.add_excludes(spec, self.model)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        if robot is not None:
            self._home()
        else:
            for arm in self.arms:
                self.data.mocap_pos[self._mocap(arm)] = [0.5, 0.0, 0.3]
                mujoco.mj_forward(self.model, self.data)
                self.weld(f"{arm}_drive", f"{arm}_target", f"{arm}_gripper_base")
                self.model.eq_data[self._eq(f"{arm}_drive"), 3:10] = [0, 0, 0, 1, 0, 0, 0]
        mujoco.mj_forward(self.model, self.data)
        self.grasped: dict[str, str] = {}  # arm -> part id
        self.mounted: dict[str, str] = {}  # arm -> tool id
        self.seated: dict[str, tuple[int, int]] = {}  # part -> (socket index, carrier index)
        self.engaged: dict[str, str] = {}  # tool -> part
        self._arm_link_geoms: dict[str, np.ndarray] = {}  # arm -> geom mask (arm_link_geoms)

    def arm_link_geoms(self, arm: str) -> np.ndarray:
        """(ngeom,) bool: geoms of ``arm``'s links outside its hand (cached: the model's geoms never change)."""
        cache = self._arm_link_geoms
        if arm not in cache:
            m = self.model
            hand = set(subtree_from(m, hand_root(self.robot, arm)))
            bit = 2 if arm == "left" else 4
            cache[arm] = np.array(
                [int(m.geom_contype[g]) == bit and m.body(m.geom_bodyid[g]).name not in hand for g in range(m.ngeom)],
                dtype=bool,
            )
        return cache[arm]

    def _home(self) -> None:
        assert self.robot is not None
        for name, value in self.robot.home().items():
            jid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if jid < 0:
                continue
            self.data.qpos[self.model.jnt_qposadr[jid]] = value
            aid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
            if aid >= 0:
                self.data.ctrl[aid] = value
        for arm in self.arms:
            aid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{arm}_gripper")
            if aid >= 0:
                self.data.ctrl[aid] = 0.02

    def park(self, arm: str, outward: float = 0.9) -> None:
        """Swing an idle arm's shoulder (first joint) outward by ``outward`` rad, out of the other's way."""
        if self.robot is None:
            return
        joint = self.robot.arms[arm].joints[0]
        sign = -1.0 if arm == "right" else 1.0
        j = self.model.joint(joint)
        lo, hi = self.model.jnt_range[j.id]
        q = float(np.clip(self.data.qpos[j.qposadr[0]] + sign * outward, lo, hi))
        self.data.qpos[j.qposadr[0]] = q
        aid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_ACTUATOR, joint)
        if aid >= 0:
            self.data.ctrl[aid] = q
        mujoco.mj_forward(self.model, self.data)

    # ---- names and poses --------------------------------------------------------------------
    def _gripper_body(self, arm: str) -> str:
        return f"{arm}_gripper_base"

    def _mocap(self, arm: str) -> int:
        return int(self.model.body(f"{arm}_target").mocapid[0])

    def _eq(self, name: str) -> int:
        eid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_EQUALITY, name)
        if eid < 0:
            raise ExecutionError(f"no equality {name!r} in the workcell")
        return eid

    def pose(self, body: str) -> FloatArray:
        """True pose (4x4, base frame) of a body's frame (an object id gives its model frame)."""
        # MuJoCo's own rotation matrix of the body (computed with its quaternion at every
        # kinematics pass): this runs several times per control tick
        i = self.model.body(body).id
        T = np.eye(4)
        T[:3, :3] = self.data.xmat[i].reshape(3, 3)
        T[:3, 3] = self.data.xpos[i]
        return T

    def site_pose(self, site: str) -> FloatArray:
        """True pose (4x4, base frame) of a site."""
        s = self.model.site(site)
        T = np.eye(4)
        T[:3, :3] = self.data.site_xmat[s.id].reshape(3, 3)
        T[:3, 3] = self.data.site_xpos[s.id]
        return T

    def gripper_site(self, arm: str) -> str:
        """The gripper site of an arm (left_gripper, right_gripper)."""
        return f"{arm}_gripper"

    def set_object_pose(self, oid: str, T: FloatArray) -> None:
        """Teleport a movable object (the operator placing it); velocities zeroed."""
        j = self.model.joint(f"{oid}_free")
        a, v = int(j.qposadr[0]), int(j.dofadr[0])
        self.data.qpos[a : a + 3] = T[:3, 3]
        self.data.qpos[a + 3 : a + 7] = mj_quat(T)
        self.data.qvel[v : v + 6] = 0.0
        mujoco.mj_forward(self.model, self.data)

    # ---- welds ----------------------------------------------------------------------------------
    def weld(self, name: str, body1: str, body2: str) -> None:
        """Switch on weld ``name`` at the current relative pose of body2 in body1 (no jump)."""
        eid = self._eq(name)
        rel = inv_T(self.pose(body1)) @ self.pose(body2)
        self.model.eq_data[eid, 0:3] = 0.0
        self.model.eq_data[eid, 3:6] = rel[:3, 3]
        self.model.eq_data[eid, 6:10] = mj_quat(rel)
        self.data.eq_active[eid] = 1

    def unweld(self, name: str) -> None:
        """Switch off an equality."""
        self.data.eq_active[self._eq(name)] = 0

    def grasp(self, arm: str, part: str) -> None:
        """Close the gripper on ``part`` where it is (no relative motion afterwards: paper §5)."""
        if arm in self.grasped or arm in self.mounted:
            raise ExecutionError(f"{arm} gripper is not free")
        self.unseat(part)
        self.weld(f"hold:{arm}:{part}", f"{arm}_tool_mount", part)
        self.grasped[arm] = part
        self._finger(arm, 0.0)

    def release(self, arm: str) -> str | None:
        """Open the gripper; returns the part released (it then falls, or sits in a hole: contacts)."""
        part = self.grasped.pop(arm, None)
        if part is not None:
            self.unweld(f"hold:{arm}:{part}")
        self._finger(arm, 0.02)
        return part

    def grasp_frame(self, arm: str) -> FloatArray:
        """True pose (4x4, base frame) of the grasp centre between the finger pads (body ``<arm>_tool_mount``).

        Catalogue grasp frames are poses of this frame in an object's model frame.
        """
        return self.pose(f"{arm}_tool_mount")

    def mount(self, arm: str, tool: str, T_gripper_tool: FloatArray | None = None) -> None:
        """The operator fixes ``tool`` in the gripper (paper §5), by default at its catalogue grasp frame.

        T_gripper_tool: the tool's pose in the grasp-centre frame (see grasp_frame).
        """
        if arm in self.grasped or arm in self.mounted:
            raise ExecutionError(f"{arm} gripper is not free")
        obj = self.objects[tool]
        if T_gripper_tool is None:
            T_gripper_tool = inv_T(obj.grasps[0]) if obj.grasps else np.eye(4)
        self.set_object_pose(tool, self.grasp_frame(arm) @ T_gripper_tool)
        self.weld(f"hold:{arm}:{tool}", f"{arm}_tool_mount", tool)
        self.mounted[arm] = tool
        self._finger(arm, 0.0)

    def unmount(self, arm: str, T_base_rest: FloatArray) -> None:
        """The operator takes the tool off and puts it down at ``T_base_rest``."""
        tool = self.mounted.pop(arm, None)
        if tool is None:
            return
        self.engaged.pop(tool, None)
        for name in self._eq_names(f"engage:{tool}:"):
            self.unweld(name)
        self.unweld(f"hold:{arm}:{tool}")
        self.set_object_pose(tool, T_base_rest)
        self._finger(arm, 0.02)

    def _eq_names(self, prefix: str) -> list[str]:
        return [
            self.model.equality(i).name
            for i in range(self.model.neq)
            if self.model.equality(i).name.startswith(prefix)
        ]

    def _finger(self, arm: str, opening: float) -> None:
        aid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"{arm}_gripper")
        if aid >= 0:
            self.data.ctrl[aid] = opening

    # ---- sockets --------------------------------------------------------------------------------
    def socket_pose(self, index: int) -> FloatArray:
        """True pose (4x4, base frame) of a socket's mouth."""
        s = self.sockets[index]
        return self.pose(s.owner) @ s.T_owner_mouth

    def seat(self, part: str, socket: int, centre: bool = True) -> None:
        """Weld ``part`` to a free carrier of ``socket`` placed at the part's axial position and angle."""
        used = {c for (si, c) in self.seated.values() if si == socket}
        free = [c for c in range(CARRIERS_PER_SOCKET) if c not in used]
        if not free:
            raise ExecutionError(f"socket {self.sockets[socket].name} is full")
        c = free[0]
        s = self.sockets[socket]
        T_mouth_part = inv_T(self.socket_pose(socket)) @ self.pose(part)
        if centre:
            # the hole's lead-in chamfer centres the part on its axis, upright
            yaw = np.arctan2(T_mouth_part[1, 0], T_mouth_part[0, 0])
            c_, s_ = np.cos(yaw), np.sin(yaw)
            T_mouth_part = np.array(
                [
                    [c_, -s_, 0.0, 0.0],
                    [s_, c_, 0.0, 0.0],
                    [0.0, 0.0, 1.0, T_mouth_part[2, 3]],
                    [0, 0, 0, 1.0],
                ]
            )
            self.set_object_pose(part, self.socket_pose(socket) @ T_mouth_part)
        m, d = self.model, self.data
        js, jh = m.joint(f"{s.name}/slide{c}"), m.joint(f"{s.name}/hinge{c}")
        d.qpos[js.qposadr[0]] = T_mouth_part[2, 3]
        d.qpos[jh.qposadr[0]] = np.arctan2(T_mouth_part[1, 0], T_mouth_part[0, 0])
        d.qvel[js.dofadr[0]] = d.qvel[jh.dofadr[0]] = 0.0
        mujoco.mj_forward(m, d)
        self.weld(f"seat:{s.name}:{c}:{part}", f"{s.name}/carrier{c}", part)
        # friction holds a seated shank's weight: MuJoCo's soft friction loss would let the
        # weight drive the slide at a few mm/s, so the weight is compensated while seated; a
        # bored part (a nut) is not held by its bore and slides down until it rests
        if not any(s.subtract and s.kind == "cylinder" for s in self.objects[part].solids):
            self.model.body_gravcomp[self.model.body(part).id] = 1.0
        pitch = self.objects[part].thread_pitch
        if pitch > 0:
            # slide = c0 - pitch/(2 pi) * hinge: turning about +z drives the part down (executor docs)
            eid = self._eq(f"thread:{s.name}:{c}")
            k = -pitch / (2 * np.pi)
            m.eq_data[eid, :5] = [
                d.qpos[js.qposadr[0]] - k * d.qpos[jh.qposadr[0]],
                k,
                0.0,
                0.0,
                0.0,
            ]
            d.eq_active[eid] = 1
        self.seated[part] = (socket, c)

    def unseat(self, part: str) -> None:
        """Take ``part`` out of its socket (it becomes free)."""
        if part not in self.seated:
            return
        si, c = self.seated.pop(part)
        s = self.sockets[si]
        self.unweld(f"seat:{s.name}:{c}:{part}")
        self.model.body_gravcomp[self.model.body(part).id] = 0.0
        self.unweld(f"thread:{s.name}:{c}")

    def turn_seated(self, part: str, delta: float) -> None:
        """Turn a seated part about its socket axis by ``delta`` rad (a threaded part advances with it)."""
        si, c = self.seated[part]
        s = self.sockets[si]
        m, d = self.model, self.data
        js, jh = m.joint(f"{s.name}/slide{c}"), m.joint(f"{s.name}/hinge{c}")
        d.qpos[jh.qposadr[0]] += delta
        pitch = self.objects[part].thread_pitch
        if pitch > 0:
            d.qpos[js.qposadr[0]] += -pitch / (2 * np.pi) * delta
        d.qvel[jh.dofadr[0]] = d.qvel[js.dofadr[0]] = 0.0

    def carrier_joints(self, part: str) -> tuple[float, float]:
        """(slide m, hinge rad) of the carrier a seated part rides on."""
        si, c = self.seated[part]
        s = self.sockets[si]
        m, d = self.model, self.data
        return (
            float(d.qpos[m.joint(f"{s.name}/slide{c}").qposadr[0]]),
            float(d.qpos[m.joint(f"{s.name}/hinge{c}").qposadr[0]]),
        )

    # ---- stand-in hand --------------------------------------------------------------------------
    def drive_standin(self, arm: str, T_base_gripper: FloatArray) -> None:
        """Move the stand-in hand's mocap target (robot-less worlds only)."""
        if self.robot is not None:
            raise ExecutionError("the world has a robot; drive it through its joints")
        k = self._mocap(arm)
        self.data.mocap_pos[k] = T_base_gripper[:3, 3]
        self.data.mocap_quat[k] = mj_quat(T_base_gripper)

    def reset_standin(self, arm: str, T_base_gripper: FloatArray) -> None:
        """Put the stand-in hand and its target at a pose at once."""
        self.drive_standin(arm, T_base_gripper)
        j = self.model.joint(f"{arm}_hand_free")
        a = int(j.qposadr[0])
        self.data.qpos[a : a + 3] = T_base_gripper[:3, 3]
        self.data.qpos[a + 3 : a + 7] = mj_quat(T_base_gripper)
        mujoco.mj_forward(self.model, self.data)
