"""Deterministic IK for reach questions: can an arm put its grasp centre at given poses, clear of
the robot's own body, with the same answer on any machine and under any load.

``ReachModel`` answers pose by pose (cached) and for a ``Need``: every pose of one of its options
(an approach and its grasp as the straight move the driver makes). executor.reach turns these
answers into facts and pre-checks; the motion driver asks it for a clear solution on the branch
it is on.
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from domains.se3 import inv_T
from executor.clearance import BODY_CLEARANCE, min_distance
from executor.ik_backends import PinocchioDLS
from robots import Robot

FloatArray = np.ndarray

#: IK acceptance (the executor's waypoint tolerances) and the deterministic budget.
TOL_POS = 2e-4
TOL_ROT = 2e-3
IK_ITERATIONS = 400
#: Further IK seeds (fixed, uniform in the joint ranges) when a solution passes through the robot's body.
RESEEDS = 6
RESEED_SEED = 24
#: Points IK'd along a straight approach, and the largest joint step (rad) between two of them
#: (the driver's: a larger one is another IK branch).
LINE_POINTS = 4
LINE_JUMP = 0.3



@dataclass(frozen=True)
class Need:
    """A motion an arm must be able to make: every pose of one of ``options`` (grasp centre, base frame)."""

    what: str
    subject: str
    options: tuple[tuple[FloatArray, ...], ...]
    #: the first two poses of each option are one straight move (an approach and its grasp)
    straight: bool = False


class _Ticks:
    """A clock that advances one tick per reading: the IK budget becomes an iteration count."""

    def __init__(self) -> None:
        self._count = itertools.count()

    def __call__(self) -> float:
        return float(next(self._count))


@dataclass(frozen=True)
class Miss:
    """A need an arm cannot meet: the closest pose's position (m, base frame) and IK's distance (m)."""

    arm: str
    what: str
    subject: str
    where: tuple[float, float, float]
    error_m: float
    hit: str = ""  # the arm reaches the pose only through its own body: what it would hit

    def message(self) -> str:
        """One line for the user."""
        where = [round(v, 3) for v in self.where]
        why = f"IK puts {self.hit}" if self.hit else f"IK {self.error_m * 1e3:.0f} mm off"
        return f"{self.what}: {self.subject} at {where} m is out of the {self.arm} arm's reach ({why})"


@dataclass(frozen=True)
class _Answer:
    """One IK query: reachable, the position error (m), the joints, and what a colliding solution hit."""

    ok: bool
    error: float
    q: FloatArray
    hit: str = ""


class ReachModel:
    """Deterministic pose IK of a robot's arms for grasp-centre poses, with answers cached.

    A pose is reachable when IK puts the grasp centre there within tolerance with the arm
    ``BODY_CLEARANCE`` away from the robot's own body (torso, head): a solution closer than that
    is rejected and IK is asked again from other fixed seeds (``RESEEDS`` of them).
    """

    def __init__(self, robot: Robot, *, iterations: int = IK_ITERATIONS) -> None:
        self.robot = robot
        self.iterations = iterations
        self._solvers: dict[str, PinocchioDLS] = {}
        self._m = mujoco.MjModel.from_xml_path(str(robot.mjcf_path))
        self._d = mujoco.MjData(self._m)
        self._T_grasp_site = self._grasp_to_site()
        self._cache: dict[tuple[str, bytes], _Answer] = {}
        m = self._m
        self._body_geoms = [g for g in range(m.ngeom) if m.geom_contype[g] == 1]  # torso, head
        self._arm_geoms = {name: [g for g in range(m.ngeom) if m.geom_contype[g] == bit]
                           for name, bit in (("left", 2), ("right", 4)) if name in robot.arms}
        self._qadr = {name: np.array([m.joint(j).qposadr[0] for j in arm.joints]) for name, arm in robot.arms.items()}
        rng = np.random.default_rng(RESEED_SEED)
        self._reseeds = {name: [rng.uniform(m.jnt_range[[m.joint(j).id for j in arm.joints], 0],
                                            m.jnt_range[[m.joint(j).id for j in arm.joints], 1])
                                for _ in range(RESEEDS)] for name, arm in robot.arms.items()}

    def _home_qpos(self) -> None:
        m, d = self._m, self._d
        d.qpos[:] = m.qpos0
        for name, value in self.robot.home().items():
            d.qpos[m.joint(name).qposadr[0]] = value

    def _grasp_to_site(self) -> dict[str, FloatArray]:
        """Per arm, the gripper site in the grasp-centre frame (body ``<arm>_tool_mount``)."""
        m, d = self._m, self._d
        self._home_qpos()
        mujoco.mj_forward(m, d)
        out = {}
        for name, arm in self.robot.arms.items():
            b, s = m.body(f"{name}_tool_mount").id, m.site(arm.site).id
            T_b, T_s = np.eye(4), np.eye(4)
            T_b[:3, :3], T_b[:3, 3] = d.xmat[b].reshape(3, 3), d.xpos[b]
            T_s[:3, :3], T_s[:3, 3] = d.site_xmat[s].reshape(3, 3), d.site_xpos[s]
            out[name] = inv_T(T_b) @ T_s
        return out

    def body_hit(self, arm: str, q: FloatArray) -> str:
        """'' when the arm at joints ``q`` keeps BODY_CLEARANCE from the robot's torso and head, else the bodies too close."""
        if arm not in self._arm_geoms or not self._body_geoms:
            return ""
        m, d = self._m, self._d
        self._home_qpos()
        d.qpos[self._qadr[arm]] = q
        mujoco.mj_kinematics(m, d)
        dist, g1, g2 = min_distance(m, d, self._arm_geoms[arm], self._body_geoms, 2 * BODY_CLEARANCE)
        if dist >= BODY_CLEARANCE:
            return ""
        return f"{m.body(m.geom_bodyid[g1]).name} within {BODY_CLEARANCE * 1e3:.0f} mm of the {m.body(m.geom_bodyid[g2]).name}"

    def _solver(self, arm: str) -> PinocchioDLS:
        if arm not in self._solvers:
            s = PinocchioDLS(self.robot, arm, self.robot.arms[arm].site)
            s.clock = _Ticks()
            self._solvers[arm] = s
        return self._solvers[arm]

    def pose(self, arm: str, T_grasp: FloatArray) -> tuple[bool, float]:
        """(reachable, IK position error in m) for the grasp centre at ``T_grasp`` (base frame)."""
        a = self._solve(arm, T_grasp)
        return a.ok, a.error

    def joints(self, arm: str, T_grasp: FloatArray) -> FloatArray | None:
        """The arm's joints (7,) putting the grasp centre at ``T_grasp`` clear of the robot's body, None when none."""
        a = self._solve(arm, T_grasp)
        return a.q if a.ok else None

    def joints_near(self, arm: str, T_grasp: FloatArray, seed: FloatArray) -> FloatArray | None:
        """Joints for ``T_grasp`` IK finds from ``seed`` (the same branch), when clear of the robot's body."""
        r = self._solver(arm).solve(np.ascontiguousarray(np.asarray(T_grasp, dtype=float) @ self._T_grasp_site[arm]),
                                    np.asarray(seed, dtype=float), TOL_POS, TOL_ROT, float(self.iterations))
        q = np.array(r.q, dtype=float)
        return q if r.success and not self.body_hit(arm, q) else None

    def _solve(self, arm: str, T_grasp: FloatArray) -> _Answer:
        T = np.ascontiguousarray(np.asarray(T_grasp, dtype=float) @ self._T_grasp_site[arm])
        key = (arm, np.round(T, 9).tobytes())
        if key not in self._cache:
            s = self._solver(arm)
            seeds = [np.asarray(self.robot.arms[arm].home, dtype=float), *self._reseeds[arm]]
            answer = None
            for seed in seeds:
                r = s.solve(T, seed, TOL_POS, TOL_ROT, float(self.iterations))
                q = np.array(r.q, dtype=float)
                q.setflags(write=False)
                if not r.success:  # out of reach from home: other seeds would not change that
                    answer = answer or _Answer(False, float(r.error_pos), q)
                    break
                hit = self.body_hit(arm, q)
                if not hit:
                    answer = _Answer(True, float(r.error_pos), q)
                    break
                answer = answer or _Answer(False, 0.0, q, hit)
            assert answer is not None
            self._cache[key] = answer
        return self._cache[key]

    def _line(self, arm: str, start: _Answer, T0: FloatArray, T1: FloatArray) -> _Answer:
        """The straight move from ``T0`` (solved: ``start``) to ``T1`` as the driver makes it: IK of
        points along it, each seeded from the last, clear of the robot's body and with no joint
        jumping more than ``LINE_JUMP`` (another IK branch: the arm would swing between them)."""
        key = (arm, np.round(T1, 9).tobytes() + np.round(start.q, 9).tobytes())
        if key not in self._cache:
            s = self._solver(arm)
            q, answer = start.q, None
            for a in np.linspace(0.0, 1.0, LINE_POINTS + 1)[1:]:
                T = T0.copy()
                T[:3, 3] = (1 - a) * T0[:3, 3] + a * T1[:3, 3]
                if a == 1.0:
                    T = T1
                r = s.solve(np.ascontiguousarray(T @ self._T_grasp_site[arm]), q, TOL_POS, TOL_ROT, float(self.iterations))
                q1 = np.array(r.q, dtype=float)
                if not r.success:
                    answer = _Answer(False, float(r.error_pos), q1)
                    break
                hit = self.body_hit(arm, q1)
                if not hit and np.abs(q1 - q).max() > LINE_JUMP:
                    hit = "the arm on another IK branch on its way down"
                if hit:
                    answer = _Answer(False, 0.0, q1, hit)
                    break
                q = q1
            q.setflags(write=False)
            self._cache[key] = answer or _Answer(True, 0.0, q)
        return self._cache[key]

    def _option(self, arm: str, option: Sequence[FloatArray], straight: bool) -> tuple[FloatArray, _Answer] | None:
        """The first pose of ``option`` the arm misses, with IK's answer (None: it makes them all)."""
        prev: _Answer | None = None
        for i, T in enumerate(option):
            a = self._solve(arm, T)
            if a.ok and straight and i == 1 and prev is not None:
                a = self._line(arm, prev, option[0], T)
            if not a.ok:
                return T, a
            prev = a
        return None

    def meets(self, arm: str, need: Need) -> Miss | None:
        """None when every pose of one option is reachable, else where the closest option fails."""
        best: tuple[float, FloatArray, str] | None = None
        for option in need.options:
            failed = self._option(arm, option, need.straight)
            if failed is None:
                return None
            T, a = failed
            if best is None or a.error < best[0]:
                best = (a.error, T, a.hit)
        assert best is not None
        x, y, z = (float(v) for v in best[1][:3, 3])
        return Miss(arm, need.what, need.subject, (x, y, z), best[0], best[2])


_MODELS: dict[tuple[str, str], ReachModel] = {}


def model_for(robot: Robot) -> ReachModel:
    """The shared ReachModel of a robot (built once: its answers are cached)."""
    key = (robot.name, str(robot.mjcf_path))
    if key not in _MODELS:
        _MODELS[key] = ReachModel(robot)
    return _MODELS[key]
