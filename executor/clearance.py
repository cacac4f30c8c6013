"""Clearance between the robot's arms, with what they hold, in a scratch copy of the MuJoCo state.

An arm's *body* here is every geom of its links (hand and fingers included) plus the geoms of
the part it grasps or the tool mounted on it, which move rigidly with its tool mount. Distances
are MuJoCo's signed geom distances (``mj_geomDistance``, negative when they overlap), capped at
``distmax``: a configuration farther apart than that is simply clear.

``ArmClearance.along`` answers the question the executor asks before an arm moves: along these
joint waypoints of arm A, how close does A come to arm B where B stands now? ``watch`` counts
the arm-arm contacts that really happen in the simulation (for the measurements).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from domains.se3 import inv_T, make_T, matrix_to_quat, quat_to_matrix
from executor.sim.world import World

FloatArray = np.ndarray

#: Contact bits of the robot's arms in the robot's scene (robots/baxter/baxter.xml).
ARM_BITS = {"left": 2, "right": 4}
#: The robot's own bodies (besides its arms) in its MJCF.
ROBOT_BODIES = ("torso", "head", "pedestal")
#: Clearance (m) an arm keeps from the robot's torso and head: the servo strays about 2 mm from its
#: commanded path, so a path that merely misses them is not enough.
BODY_CLEARANCE = 0.01
#: Beyond this (m) two bodies are clear and their exact distance does not matter.
DISTMAX = 0.25


@dataclass(frozen=True)
class Closest:
    """The closest approach of two arms' bodies: distance (m), the waypoint index, and the bodies."""

    distance: float
    index: int
    bodies: tuple[str, str]

    def describe(self) -> str:
        """One phrase: "12 mm between right_hand and hammer at waypoint 4"."""
        gap = f"{self.distance * 1e3:.0f} mm apart" if self.distance >= 0 else f"{-self.distance * 1e3:.0f} mm deep"
        return f"{self.bodies[0]} and {self.bodies[1]} {gap} at waypoint {self.index + 1}"


def min_distance(
    m: mujoco.MjModel, d: mujoco.MjData, ga: Sequence[int], gb: Sequence[int], distmax: float
) -> tuple[float, int, int]:
    """Smallest signed distance between two geom sets (capped at ``distmax``) and the closest pair;
    bounding spheres skip the pairs that cannot be closer."""
    A, B = np.asarray(ga), np.asarray(gb)
    gap = np.linalg.norm(d.geom_xpos[A][:, None, :] - d.geom_xpos[B][None, :, :], axis=2)
    gap -= m.geom_rbound[A][:, None] + m.geom_rbound[B][None, :]
    best, pair = distmax, (int(A[0]), int(B[0]))
    for i, j in zip(*np.nonzero(gap < distmax), strict=True):
        if gap[i, j] >= best:
            continue
        g1, g2 = int(A[i]), int(B[j])
        dist = mujoco.mj_geomDistance(m, d, g1, g2, best, None)
        if dist < best:
            best, pair = dist, (g1, g2)
    return best, pair[0], pair[1]


class ArmClearance:
    """Distances between the arms of a World (with a robot) in a scratch MjData."""

    def __init__(self, world: World) -> None:
        if world.robot is None:
            raise ValueError("arm clearance needs a world with a robot")
        self.world = world
        m = world.model
        self.scratch = mujoco.MjData(m)
        self._link_geoms = {
            arm: np.flatnonzero(m.geom_contype == bit).tolist() for arm, bit in ARM_BITS.items() if arm in world.arms
        }
        self._qadr = {
            arm: np.array([m.joint(j).qposadr[0] for j in world.robot.arms[arm].joints]) for arm in world.arms
        }

    # ---- what moves with an arm ----------------------------------------------------------------
    def held(self, arm: str) -> str | None:
        """The object the arm carries (grasped part or mounted tool), if any."""
        return self.world.grasped.get(arm) or self.world.mounted.get(arm)

    def body_geoms(self, arm: str) -> list[int]:
        """Geoms of the arm's links and of what it holds."""
        m = self.world.model
        out = list(self._link_geoms[arm])
        obj = self.held(arm)
        if obj is not None:
            bid = m.body(obj).id
            out += np.flatnonzero(m.geom_bodyid == bid).tolist()
        return out

    def _set(self, q: Mapping[str, FloatArray]) -> None:
        """Scratch state: the world's, with the given arms' joints and their held objects carried along."""
        w, m, d = self.world, self.world.model, self.scratch
        d.qpos[:] = w.data.qpos
        rel = {}
        for arm in q:
            obj = self.held(arm)
            if obj is not None:
                rel[arm] = (obj, inv_T(w.pose(f"{arm}_tool_mount")) @ w.pose(obj))
            d.qpos[self._qadr[arm]] = q[arm]
        mujoco.mj_kinematics(m, d)
        if not rel:
            return
        for arm, (obj, T_rel) in rel.items():
            b = m.body(f"{arm}_tool_mount").id
            T = make_T(quat_to_matrix(d.xquat[b]), d.xpos[b]) @ T_rel
            j = m.joint(f"{obj}_free")
            a = int(j.qposadr[0])
            d.qpos[a : a + 3] = T[:3, 3]
            d.qpos[a + 3 : a + 7] = matrix_to_quat(T[:3, :3])
        mujoco.mj_kinematics(m, d)

    def scene_geoms(self, arm: str) -> list[int]:
        """Geoms of the workcell an arm may not touch on its way to a parking: table, turntable, loose objects."""
        m = self.world.model
        robot_bodies = {"world", *ROBOT_BODIES}
        held = {m.body(o).id for o in (self.held(a) for a in self.world.arms) if o is not None}
        out = []
        for g in np.flatnonzero(m.geom_contype == 1).tolist():
            b = int(m.geom_bodyid[g])
            if m.body(b).name not in robot_bodies and b not in held:
                out.append(g)
        return out

    def _closest(self, ga: Sequence[int], gb: Sequence[int], distmax: float) -> tuple[float, int, int]:
        return min_distance(self.world.model, self.scratch, ga, gb, distmax)

    def _name(self, g: int) -> str:
        m = self.world.model
        return str(m.body(m.geom_bodyid[g]).name)

    # ---- questions -----------------------------------------------------------------------------
    def _sweep(self, arm: str, qs: FloatArray, targets: Sequence[int], distmax: float,
               fixed: Mapping[str, FloatArray] | None = None) -> Closest:
        """Closest approach of ``arm``'s body moving through ``qs`` to the geoms ``targets``."""
        ga = self.body_geoms(arm)
        best = Closest(distmax, 0, ("", ""))
        if not targets:
            return best
        for i, q in enumerate(np.atleast_2d(np.asarray(qs, dtype=float))):
            self._set({**(fixed or {}), arm: q})
            dist, g1, g2 = self._closest(ga, targets, best.distance)
            if dist < best.distance:
                best = Closest(dist, i, (self._name(g1), self._name(g2)))
        return best

    def along(
        self,
        arm: str,
        qs: FloatArray,
        other: str,
        *,
        other_q: FloatArray | None = None,
        distmax: float = DISTMAX,
    ) -> Closest:
        """Closest approach of ``arm`` moving through joint waypoints ``qs`` (n, 7) to ``other``,
        standing where it is or at ``other_q``."""
        fixed = None if other_q is None else {other: np.asarray(other_q, dtype=float)}
        return self._sweep(arm, qs, self.body_geoms(other), distmax, fixed)

    def to_scene(self, arm: str, qs: FloatArray, distmax: float = DISTMAX) -> Closest:
        """Closest approach of ``arm`` (with what it holds) moving through ``qs`` to the table and loose objects."""
        return self._sweep(arm, qs, self.scene_geoms(arm), distmax)

    def to_objects(self, arm: str, qs: FloatArray, poses: Mapping[str, FloatArray], distmax: float = DISTMAX) -> Closest:
        """Closest approach of ``arm`` (with what it holds) moving through ``qs`` to the objects of
        ``poses``, each put at the pose given (4x4, base frame: where the robot observes it)."""
        m = self.world.model
        bodies = {m.body(o).id for o in poses}
        targets = [g for g in np.flatnonzero(m.geom_contype == 1).tolist() if int(m.geom_bodyid[g]) in bodies]
        ga = self.body_geoms(arm)
        best = Closest(distmax, 0, ("", ""))
        if not targets:
            return best
        for i, q in enumerate(np.atleast_2d(np.asarray(qs, dtype=float))):
            self._set({arm: q})
            for oid, T in poses.items():
                a = int(m.joint(f"{oid}_free").qposadr[0])
                self.scratch.qpos[a : a + 3] = np.asarray(T)[:3, 3]
                self.scratch.qpos[a + 3 : a + 7] = matrix_to_quat(np.asarray(T)[:3, :3])
            mujoco.mj_kinematics(m, self.scratch)
            dist, g1, g2 = self._closest(ga, targets, best.distance)
            if dist < best.distance:
                best = Closest(dist, i, (self._name(g1), self._name(g2)))
        return best

    def robot_geoms(self) -> list[int]:
        """Geoms of the robot's own body the arms must stay out of: torso, head."""
        m = self.world.model
        return [g for g in np.flatnonzero(m.geom_contype == 1).tolist()
                if m.body(m.geom_bodyid[g]).name in ROBOT_BODIES]

    def to_body(self, arm: str, qs: FloatArray, distmax: float = 2 * BODY_CLEARANCE) -> Closest:
        """Closest approach of ``arm`` (with what it holds) moving through ``qs`` to the robot's torso and head."""
        return self._sweep(arm, qs, self.robot_geoms(), distmax)

    def between(self, q: Mapping[str, FloatArray], a: str, b: str, distmax: float = DISTMAX) -> float:
        """Distance (m) between arms ``a`` and ``b`` with the joints ``q`` (arms not given: where they stand)."""
        self._set(q)
        return self._closest(self.body_geoms(a), self.body_geoms(b), distmax)[0]


def arm_contacts(world: World) -> list[tuple[str, str]]:
    """Contacts in the live simulation between one arm's body and the other's (bodies named)."""
    if world.robot is None or len(world.arms) < 2:
        return []
    m, d = world.model, world.data
    owner = np.zeros(m.nbody, dtype=int)  # 0 none, else ARM_BITS of the arm holding / being the body
    for arm, bit in ARM_BITS.items():
        if arm not in world.arms:
            continue
        owner[m.geom_bodyid[m.geom_contype == bit]] = bit
        obj = world.grasped.get(arm) or world.mounted.get(arm)
        if obj is not None:
            owner[m.body(obj).id] = bit
    if d.ncon == 0:
        return []
    # this runs every control tick: the contacts between the two arms' bodies in one numpy pass
    bodies = m.geom_bodyid[d.contact.geom[: d.ncon]]
    own = owner[bodies]
    hit = (own[:, 0] != 0) & (own[:, 1] != 0) & (own[:, 0] != own[:, 1]) & (d.contact.dist[: d.ncon] < 0)
    return [(m.body(int(b1)).name, m.body(int(b2)).name) for b1, b2 in bodies[hit]]
