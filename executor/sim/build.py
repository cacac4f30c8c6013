"""The MjSpec of a workcell: the robot's scene (or a stand-in hand), one body per object with its
geoms and markers, carrier bodies in every socket, and the equalities switched on at run time
(grasps and mounts, seats, threads, tool engagement)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from domains.se3 import FloatArray
from executor.sim.geometry import decompose
from executor.sim.objects import Friction, ObjectModel, Socket, _volume
from robots import Robot

#: Contact bits of the robot's scene (robots/baxter/baxter.xml): 1 world, 2 left arm, 4 right arm.
CONTYPE_OBJECT, CONAFFINITY_OBJECT = 1, 7
#: Carriers per socket: a nut and a screw may share one hole.
CARRIERS_PER_SOCKET = 2
#: Stand-in hand: tool mount offset along the gripper z axis (m), like Baxter's.
STANDIN_TOOLMOUNT_Z = 0.035


def mj_quat(T: FloatArray) -> FloatArray:
    """MuJoCo (w, x, y, z) quaternion of a pose's rotation (scipy's conversion)."""
    x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
    return np.array([w, x, y, z])


class SpecBuilder:
    """Builds the MjSpec of a workcell (World compiles it, twice: excludes need the model's bodies)."""

    def __init__(
        self,
        objects: Mapping[str, ObjectModel],
        robot: Robot | None,
        fixed: Sequence[str],
        friction: Friction,
        sockets: Sequence[Socket],
        arms: Sequence[str],
        no_contact: Sequence[tuple[str, str]],
    ) -> None:
        self.objects, self.robot, self.fixed, self.friction = objects, robot, tuple(fixed), friction
        self.sockets, self.arms, self.no_contact = list(sockets), tuple(arms), list(no_contact)

    def spec(self, timestep: float) -> mujoco.MjSpec:
        """The robot's scene or a stand-in hand, with the simulation options."""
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

    def add_objects(self, spec: mujoco.MjSpec, placements: Mapping[str, FloatArray]) -> None:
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
                # weightless: the carrier only holds a seated part on the socket's joints
                car = owner.add_body(
                    name=f"{s.name}/carrier{c}", pos=M[:3, 3], quat=mj_quat(M), gravcomp=1.0
                )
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

    def add_equalities(self, spec: mujoco.MjSpec) -> None:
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

    def add_excludes(self, spec: mujoco.MjSpec, model: mujoco.MjModel) -> None:
        """Collision excludes: needs the compiled model's bodies."""
        # a held object never collides with the hand holding it (fingers close around it)
        m = model
        for arm in self.arms:
            hand_bodies = subtree_from(m, hand_root(self.robot, arm))
            for oid in self.objects:
                if oid in self.fixed:
                    continue
                for b in hand_bodies:
                    spec.add_exclude(bodyname1=b, bodyname2=oid)
        for a, b in self.no_contact:
            spec.add_exclude(bodyname1=a, bodyname2=b)


def hand_root(robot: Robot | None, arm: str) -> str:
    """The body whose subtree is ``arm``'s hand (the stand-in hand without a robot)."""
    return f"{arm}_hand" if robot is not None else f"{arm}_gripper_base"


def subtree_from(m: mujoco.MjModel, root: str) -> list[str]:
    """Names of the bodies in the subtree of body ``root``."""
    rid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, root)
    out = []
    for b in range(m.nbody):
        x = b
        while x > 0 and x != rid:
            x = int(m.body_parentid[x])
        if x == rid:
            out.append(m.body(b).name)
    return out
