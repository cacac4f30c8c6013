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
from dataclasses import dataclass, field

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from domains.catalogue import ObjectSpec
from domains.errors import EngineError, ExecutionError
from domains.se3 import FloatArray, inv_T, make_T
from executor.sim.geometry import Solid, decompose
from robots import Robot

#: Contact bits of the robot's scene (robots/baxter/baxter.xml): 1 world, 2 left arm, 4 right arm.
CONTYPE_OBJECT, CONAFFINITY_OBJECT = 1, 7
#: Carriers per socket: a nut and a screw may share one hole.
CARRIERS_PER_SOCKET = 2
#: Stand-in hand: tool mount offset along the gripper z axis (m), like Baxter's.
STANDIN_TOOLMOUNT_Z = 0.035


@dataclass(frozen=True)
class ObjectModel:
    """What the world needs of a catalogue object (poses are 4x4 in the object's model frame).

    markers: T_model_marker per tracking marker (Eq. 26's T_r2a / T_p2a); grasps: gripper-site
    poses of the overhead grasps; tcp: a tool's working frame (z down along the approach);
    symmetry_order: rotational symmetry about the model z axis (1 none, 0 continuous);
    thread_pitch: m per turn for threaded parts (0 for none).
    """

    id: str
    kind: str
    solids: tuple[Solid, ...]
    mass: float
    markers: tuple[FloatArray, ...] = field(default_factory=lambda: (np.eye(4),))
    grasps: tuple[FloatArray, ...] = field(default_factory=tuple)
    symmetry_order: int = 1
    rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.6, 1.0)
    tcp: FloatArray | None = None
    thread_pitch: float = 0.0


@dataclass(frozen=True)
class Socket:
    """A hole of ``owner``: mouth frame (z out of the hole, origin on the surface), radius and depth (m)."""

    name: str
    owner: str
    T_owner_mouth: FloatArray
    radius: float
    depth: float
    square: bool = False  # a square hole of half-width ``radius`` (axes of the mouth frame)

    def fits(self, x: float, y: float, r: float, slack: float = 1.5e-3) -> bool:
        """Whether a shaft of radius ``r`` (m) with its axis at (x, y) in the mouth frame finds the hole.

        ``slack`` is the lead-in (chamfer) that guides a compliant part into the hole.
        """
        room = self.radius - r + slack
        if self.square:
            return abs(x) <= room and abs(y) <= room
        return float(np.hypot(x, y)) <= room


@dataclass(frozen=True)
class Friction:
    """Friction loss of the socket joints (the simplified contact model of parts in holes)."""

    slide: float = 25.0  # N: axial friction a strike must overcome
    hinge: float = 0.6  # N m: torque a wrench or screwdriver must overcome
    slide_damping: float = 40.0  # N s/m
    hinge_damping: float = 0.05  # N m s/rad


def mj_pose(p: FloatArray, q_wxyz: FloatArray) -> FloatArray:
    """4x4 pose from a MuJoCo position and (w, x, y, z) quaternion (scipy's conversion)."""
    q = np.asarray(q_wxyz, dtype=float)
    return make_T(Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix(), p)


def mj_quat(T: FloatArray) -> FloatArray:
    """MuJoCo (w, x, y, z) quaternion of a pose's rotation (scipy's conversion)."""
    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    return np.array([w, x, y, z])


def object_model(spec: ObjectSpec) -> ObjectModel:
    """The executor's view of a catalogue object (hexagonal prisms collide as their inscribed cylinder)."""
    solids = []
    for p in spec.primitives:
        if p.shape == "box":
            solids.append(Solid("box", tuple(p.half_size), np.asarray(p.T), p.subtract))
        else:
            r, half = p.half_size
            if p.shape == "hexprism":
                r = r * np.cos(np.pi / 6)
            solids.append(Solid("cylinder", (float(r), float(half)), np.asarray(p.T), p.subtract))
    if not solids:
        raise ExecutionError(
            f"{spec.id}: mesh-only objects cannot be simulated yet; give primitives"
        )
    rgba = (*spec.color, 1.0)
    markers = (
        tuple(np.asarray(G) @ np.asarray(spec.marker_T) for G in spec.symmetry.rotations())
        if spec.id == "screw"
        else (np.asarray(spec.marker_T),)
    )
    return ObjectModel(
        id=spec.id,
        kind=spec.kind,
        solids=tuple(solids),
        mass=float(spec.mass),
        markers=markers,
        grasps=tuple(np.asarray(g) for g in spec.grasps),
        symmetry_order=int(spec.symmetry.order),
        rgba=(float(rgba[0]), float(rgba[1]), float(rgba[2]), 1.0),
        tcp=None if spec.tip_T is None else approach_tcp(spec),
        thread_pitch=float(spec.thread_pitch or 0.0),
    )


def approach_tcp(spec: ObjectSpec) -> FloatArray:
    """A tool's working frame with z along its approach (the catalogue's, flipped if it points back)."""
    assert spec.tip_T is not None
    tcp = np.asarray(spec.tip_T, dtype=float)
    approach = np.asarray(spec.grasps[0])[:3, 2] if spec.grasps else np.array([0.0, 0.0, -1.0])
    if tcp[:3, 2] @ approach < -0.5:
        return tcp @ np.diag([1.0, -1.0, -1.0, 1.0])  # half turn about x
    return tcp


def sockets_of(obj: ObjectModel) -> list[Socket]:
    """The vertical holes of an object (subtracted solids along the model z; mouth at the top end)."""
    out = []
    for k, s in enumerate(obj.solids):
        if not s.subtract:
            continue
        T = np.asarray(s.pose, dtype=float)
        if abs(abs(T[2, 2]) - 1.0) > 1e-6:
            continue
        half = s.size[1] if s.kind == "cylinder" else s.size[2]
        radius = s.size[0] if s.kind == "cylinder" else min(s.size[0], s.size[1])
        top = max(_solid_top(o) for o in obj.solids if not o.subtract)
        mouth_z = min(T[2, 3] + half, top)
        M = np.eye(4)
        M[:3, :3] = T[:3, :3] if T[2, 2] > 0 else T[:3, :3] @ np.diag([1.0, -1.0, -1.0])
        M[:3, 3] = [T[0, 3], T[1, 3], mouth_z]
        depth = mouth_z - (T[2, 3] - half)
        out.append(
            Socket(
                f"{obj.id}/hole{k}", obj.id, M, float(radius), float(depth), square=s.kind == "box"
            )
        )
    return out


def _solid_top(s: Solid) -> float:
    T = np.asarray(s.pose, dtype=float)
    half = np.array(s.size if s.kind == "box" else (s.size[0], s.size[0], s.size[1]), dtype=float)
    return float(T[2, 3] + np.abs(T[:3, :3])[2] @ half)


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
        spec = self._spec(timestep)
        self._add_objects(spec, placements)
        self._add_equalities(spec)
        try:
            self.model = spec.compile()
        except Exception as err:  # MuJoCo raises ValueError with its compiler message
            raise EngineError(f"MuJoCo could not compile the workcell: {err}") from err
        self._add_excludes(spec)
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

    # ---- building -------------------------------------------------------------------------
    def _spec(self, timestep: float) -> mujoco.MjSpec:
        if self.robot is not None:
            spec = mujoco.MjSpec.from_file(str(self.robot.scene_path))
        else:
            spec = mujoco.MjSpec()
            spec.worldbody.add_geom(
                name="floor",
                type=mujoco.mjtGeom.mjGEOM_PLANE,
                size=[2, 2, 0.1],
                contype=1,
                conaffinity=1,
            )
            for arm in self.arms:
                tgt = spec.worldbody.add_body(name=f"{arm}_target", mocap=True)
                tgt.add_geom(
                    type=mujoco.mjtGeom.mjGEOM_SPHERE,
                    size=[0.005, 0, 0],
                    contype=0,
                    conaffinity=0,
                    rgba=[0, 1, 0, 0.3],
                )
                hand = spec.worldbody.add_body(name=f"{arm}_gripper_base", gravcomp=1.0)
                hand.add_freejoint(name=f"{arm}_hand_free")
                hand.add_geom(
                    type=mujoco.mjtGeom.mjGEOM_BOX,
                    size=[0.02, 0.04, 0.01],
                    pos=[0, 0, -0.02],
                    mass=0.5,
                    contype=2,
                    conaffinity=5,
                    rgba=[0.2, 0.2, 0.2, 1],
                )
                hand.add_site(name=f"{arm}_gripper")
                mount = hand.add_body(name=f"{arm}_tool_mount", pos=[0, 0, STANDIN_TOOLMOUNT_Z])
                mount.add_site(name=f"{arm}_tool_mount")
                mount.add_geom(
                    type=mujoco.mjtGeom.mjGEOM_SPHERE,
                    size=[0.003, 0, 0],
                    contype=0,
                    conaffinity=0,
                    mass=0.01,
                )
                spec.add_equality(
                    type=mujoco.mjtEq.mjEQ_WELD,
                    name=f"{arm}_drive",
                    name1=f"{arm}_target",
                    name2=f"{arm}_gripper_base",
                    objtype=mujoco.mjtObj.mjOBJ_BODY,
                    solref=[0.05, 1.0],
                )
        spec.option.timestep = timestep
        spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
        return spec

    def _add_objects(self, spec: mujoco.MjSpec, placements: Mapping[str, FloatArray]) -> None:
        for oid, obj in self.objects.items():
            T = np.asarray(placements[oid], dtype=float)
            body = spec.worldbody.add_body(name=oid, pos=T[:3, 3], quat=mj_quat(T))
            if oid not in self.fixed:
                body.add_freejoint(name=f"{oid}_free")
            geoms = decompose(list(obj.solids))
            volumes = [_volume(g.kind, g.size) for g in geoms]
            density = obj.mass / max(sum(volumes), 1e-12)
            for i, g in enumerate(geoms):
                gtype = (
                    mujoco.mjtGeom.mjGEOM_BOX if g.kind == "box" else mujoco.mjtGeom.mjGEOM_CYLINDER
                )
                size = list(g.size) + [0.0] * (3 - len(g.size))
                body.add_geom(
                    name=f"{oid}/g{i}",
                    type=gtype,
                    size=size,
                    pos=g.pose[:3, 3],
                    quat=mj_quat(g.pose),
                    rgba=list(obj.rgba),
                    contype=CONTYPE_OBJECT,
                    conaffinity=CONAFFINITY_OBJECT,
                    density=density,
                    condim=4,
                    friction=[0.6, 0.02, 0.002],
                    solref=[0.004, 1.0],
                )
            for k, M in enumerate(obj.markers):
                M = np.asarray(M, dtype=float)
                body.add_site(
                    name=f"{oid}/marker{k}",
                    pos=M[:3, 3],
                    quat=mj_quat(M),
                    size=[0.01, 0.01, 0.0005],
                    type=mujoco.mjtGeom.mjGEOM_BOX,
                    rgba=[0.05, 0.05, 0.05, 1],
                    group=1,
                )
        fr = self.friction
        for si, s in enumerate(self.sockets):
            owner = spec.body(s.owner)
            for c in range(CARRIERS_PER_SOCKET):
                M = s.T_owner_mouth
                car = owner.add_body(name=f"{s.name}/carrier{c}", pos=M[:3, 3], quat=mj_quat(M))
                car.add_joint(
                    name=f"{s.name}/slide{c}",
                    type=mujoco.mjtJoint.mjJNT_SLIDE,
                    axis=[0, 0, 1],
                    frictionloss=fr.slide,
                    damping=fr.slide_damping,
                    range=[-s.depth - 0.05, 0.2],
                    armature=0.01,
                )
                car.add_joint(
                    name=f"{s.name}/hinge{c}",
                    type=mujoco.mjtJoint.mjJNT_HINGE,
                    axis=[0, 0, 1],
                    frictionloss=fr.hinge,
                    damping=fr.hinge_damping,
                    armature=0.001,
                )
                car.add_geom(
                    type=mujoco.mjtGeom.mjGEOM_SPHERE,
                    size=[0.002, 0, 0],
                    contype=0,
                    conaffinity=0,
                    mass=0.02,
                    group=4,
                )
            del si

    def _add_equalities(self, spec: mujoco.MjSpec) -> None:
        weld, body = mujoco.mjtEq.mjEQ_WELD, mujoco.mjtObj.mjOBJ_BODY
        movable = [o for o in self.objects if o not in self.fixed]
        for arm in self.arms:
            for oid in movable:
                target = f"{arm}_tool_mount"
                spec.add_equality(
                    type=weld,
                    name=f"hold:{arm}:{oid}",
                    name1=target,
                    name2=oid,
                    objtype=body,
                    active=False,
                    solref=[0.004, 1.0],
                    solimp=[0.95, 0.99, 0.001, 0.5, 2.0],
                )
        parts = [o for o in movable if self.objects[o].kind == "part"]
        tools = [o for o in movable if self.objects[o].kind == "tool"]
        for s in self.sockets:
            for c in range(CARRIERS_PER_SOCKET):
                for oid in parts:
                    spec.add_equality(
                        type=weld,
                        name=f"seat:{s.name}:{c}:{oid}",
                        name1=f"{s.name}/carrier{c}",
                        name2=oid,
                        objtype=body,
                        active=False,
                        solref=[0.004, 1.0],
                    )
                spec.add_equality(
                    type=mujoco.mjtEq.mjEQ_JOINT,
                    name=f"thread:{s.name}:{c}",
                    name1=f"{s.name}/slide{c}",
                    name2=f"{s.name}/hinge{c}",
                    objtype=mujoco.mjtObj.mjOBJ_JOINT,
                    active=False,
                )
        for t in tools:
            for p in parts:
                spec.add_equality(
                    type=weld,
                    name=f"engage:{t}:{p}",
                    name1=t,
                    name2=p,
                    objtype=body,
                    active=False,
                    solref=[0.02, 1.0],
                )

    def _add_excludes(self, spec: mujoco.MjSpec) -> None:
        # a held object never collides with the hand holding it (fingers close around it)
        m = self.model
        for arm in self.arms:
            hand_bodies = self._subtree_from(m, self._hand_root(arm))
            for oid in self.objects:
                if oid in self.fixed:
                    continue
                for b in hand_bodies:
                    spec.add_exclude(bodyname1=b, bodyname2=oid)
        for a, b in self.no_contact:
            spec.add_exclude(bodyname1=a, bodyname2=b)

    def arm_link_geoms(self, arm: str) -> np.ndarray:
        """(ngeom,) bool: geoms of ``arm``'s links outside its hand (cached: the model's geoms never change)."""
        cache = self._arm_link_geoms
        if arm not in cache:
            m = self.model
            hand = set(World._subtree_from(m, self._hand_root(arm)))
            bit = 2 if arm == "left" else 4
            cache[arm] = np.array(
                [int(m.geom_contype[g]) == bit and m.body(m.geom_bodyid[g]).name not in hand for g in range(m.ngeom)],
                dtype=bool,
            )
        return cache[arm]

    def _hand_root(self, arm: str) -> str:
        return f"{arm}_hand" if self.robot is not None else f"{arm}_gripper_base"

    @staticmethod
    def _subtree_from(m: mujoco.MjModel, root: str) -> list[str]:
        rid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, root)
        out = []
        for b in range(m.nbody):
            x = b
            while x > 0 and x != rid:
                x = int(m.body_parentid[x])
            if x == rid:
                out.append(m.body(b).name)
        return out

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
        b = self.model.body(body)
        return mj_pose(self.data.xpos[b.id], self.data.xquat[b.id])

    def site_pose(self, site: str) -> FloatArray:
        """True pose (4x4, base frame) of a site."""
        s = self.model.site(site)
        T = np.eye(4)
        T[:3, :3] = self.data.site_xmat[s.id].reshape(3, 3)
        T[:3, 3] = self.data.site_xpos[s.id]
        return T

    def gripper_site(self, arm: str) -> str:
        """The gripper site of an arm (CONTRACTS.md §1: left_gripper, right_gripper)."""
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


def _volume(kind: str, size: tuple[float, ...]) -> float:
    if kind == "box":
        return 8.0 * size[0] * size[1] * size[2]
    return float(np.pi * size[0] ** 2 * 2.0 * size[1])
