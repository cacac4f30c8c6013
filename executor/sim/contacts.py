"""Assembly physics MuJoCo has no native model for: parts settling in holes, tools engaging heads.

- A released part whose axis is within the hole's clearance (and not tilted) is *seated*: welded
  to a carrier on the socket's slide + hinge joints, which have friction loss. A misaligned part
  never gets there: the board's compound geometry stops it (real contacts).
- Hammer strikes are real contacts on the seated part: an impact beats the slide friction and
  drives it down a step; a steady push of the arm's servo does not (much).
- A wrench or screwdriver *engages* (a weld to the part) only when its working frame is on the
  part's head axis within a lateral tolerance, at the right height and, modulo the head's
  symmetry, at the right angle. Turning the tool then turns the part against the hinge friction
  (a screw's slide is tied to its hinge by the thread). Pulling the tool away disengages it.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from dataclasses import dataclass

import mujoco
import numpy as np

from domains.catalogue import ObjectSpec
from domains.se3 import FloatArray, inv_T, wrap
from executor.sim.geometry import Solid
from executor.sim.objects import object_model
from executor.sim.world import World

LOG = logging.getLogger("pad.executor")

#: Largest tilt (rad) between a part's axis and the hole axis for the part to sit in the hole.
SEAT_TILT = np.deg2rad(8.0)
#: A part stands in/over a hole when its lowest point is between the hole bottom and this height (m).
SEAT_ABOVE = 0.004
#: An engaged tool slips off once it strays this many times its engagement tolerances (the
#: jaw / blade is seated on the head and the arm's compliance keeps it there).
SLIP_SLACK = 2.0


@dataclass(frozen=True)
class Engagement:
    """When a tool's working frame engages a part's head (frames: part model, z along the axis)."""

    lateral: float  # m: largest distance of the TCP from the part axis
    height: float  # m: TCP height on the axis, measured down from the part's top
    height_tol: float  # m
    angle_tol: float  # rad, modulo the head's symmetry


#: Engagement rule per tool id (a registry: add a tool by adding an entry).
ENGAGEMENTS: dict[str, Engagement] = {
    # the jaw slides over the head: a few mm of play laterally, the flats need the angle
    # (modulo the head's symmetry); the TCP sits half a head height below the top
    "wrench": Engagement(lateral=0.004, height=0.005, height_tol=0.004, angle_tol=np.deg2rad(3.0)),
    # the blade must go into the slot: tight laterally (a compliant tip centres within ~1.5 mm)
    "screwdriver": Engagement(
        lateral=0.0015, height=0.003, height_tol=0.0025, angle_tol=np.deg2rad(4.0)
    ),
}


def no_contact_pairs(objects: Iterable[str], tools: Iterable[str]) -> list[tuple[str, str]]:
    """Pairs whose contact the rules here model instead of MuJoCo (engaging tools vs parts, screw vs nut)."""
    objs = list(objects)
    pairs = [(t, p) for t in tools if t in ENGAGEMENTS for p in objs if p not in ENGAGEMENTS]
    if "screw" in objs and "nut" in objs:
        pairs.append(("screw", "nut"))  # the screw threads through the nut's bore
    return pairs


def part_extent(world: World, part: str) -> tuple[float, float, float]:
    """(bottom z, top z, radius at the bottom; 0 for a part with a bore) along its model z axis (m)."""
    return solids_extent(world.objects[part].solids)


def part_extent_of(spec: ObjectSpec) -> tuple[float, float, float]:
    """part_extent of a catalogue object."""
    return solids_extent(object_model(spec).solids)


def solids_extent(solids: tuple[Solid, ...]) -> tuple[float, float, float]:
    """(bottom z, top z, radius at the bottom; 0 with a bore) of solids along the model z axis (m)."""
    lo, hi, r_lo = np.inf, -np.inf, 0.0
    for s in solids:
        if s.subtract:
            continue
        T = np.asarray(s.pose, dtype=float)
        if s.kind == "cylinder":
            half_z = abs(T[2, 2]) * s.size[1] + np.hypot(T[2, 0], T[2, 1]) * s.size[0]
            radius = s.size[0]
        else:
            half_z = float(np.abs(T[2, :3]) @ np.asarray(s.size))
            radius = float(min(s.size[0], s.size[1]))
        if T[2, 3] - half_z < lo:
            lo, r_lo = T[2, 3] - half_z, radius
        hi = max(hi, T[2, 3] + half_z)
    has_bore = any(s.subtract and s.kind == "cylinder" for s in solids)
    return float(lo), float(hi), 0.0 if has_bore else float(r_lo)


def solids_footprint(solids: tuple[Solid, ...]) -> tuple[float, float, float, float]:
    """(x min, x max, y min, y max) in the model frame (m) that the solids cover seen from above
    (each solid's bounding box; holes left out: they remove material, never add it)."""
    corners = []
    for s in solids:
        if s.subtract:
            continue
        half = np.array([s.size[0], s.size[0], s.size[1]]) if s.kind == "cylinder" else np.asarray(s.size[:3])
        signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float)
        T = np.asarray(s.pose, dtype=float)
        corners.append((signs * half) @ T[:3, :3].T + T[:3, 3])
    pts = np.vstack(corners)
    return float(pts[:, 0].min()), float(pts[:, 0].max()), float(pts[:, 1].min()), float(pts[:, 1].max())


def footprint_of(spec: ObjectSpec) -> tuple[float, float, float, float]:
    """solids_footprint of a catalogue object."""
    return solids_footprint(object_model(spec).solids)


class AssemblyPhysics:
    """The rules above, applied to a World between simulation steps."""

    def __init__(self, world: World) -> None:
        self.world = world
        self.targets: dict[str, str] = {}  # tool -> the only part it may engage (the step's)
        self.suspended: set[str] = set()  # tools being taken away: they engage nothing
        self.engaged_at: dict[str, float] = {}  # tool -> its angle about the socket axis (rad)
        self._extents: dict[str, tuple[float, float, float]] = {}  # part -> part_extent

    def try_seat(self, part: str) -> int | None:
        """Seat a just-released part in the socket it stands in, if aligned; the socket index or None."""
        w = self.world
        lo, _, r = part_extent(w, part)
        best = None
        for si, s in enumerate(w.sockets):
            T = inv_T(w.socket_pose(si)) @ w.pose(part)
            axis = T[:3, 2]
            if np.arccos(np.clip(axis[2], -1.0, 1.0)) > SEAT_TILT:
                continue
            # where the part axis crosses the mouth plane
            t = -T[2, 3] / axis[2]
            cross = T[:3, 3] + t * axis
            lateral = float(np.hypot(cross[0], cross[1]))
            bottom = float(T[2, 3] + lo * axis[2])
            LOG.debug(
                "seat test %s in %s: lateral %.2f mm, bottom %.1f mm",
                part,
                s.name,
                lateral * 1e3,
                bottom * 1e3,
            )
            if not (-s.depth - 1e-3 <= bottom <= SEAT_ABOVE + self._stack_height(si)):
                continue
            if not s.fits(float(cross[0]), float(cross[1]), r):
                continue
            if best is None or lateral < best[1]:
                best = (si, lateral)
        LOG.debug("seat %s: %s", part, best)
        if best is None:
            return None
        w.seat(part, best[0])
        return best[0]

    def _stack_height(self, socket: int) -> float:
        """Height (m) of the bored parts (nuts, washers) already sitting on a socket."""
        h = 0.0
        for p, (si, _) in self.world.seated.items():
            if si == socket:
                lo, hi, r = part_extent(self.world, p)
                if r == 0.0:
                    h += hi - lo
        return h

    def update(self) -> None:
        """Engage/disengage mounted tools with seated parts (call every few steps)."""
        w = self.world
        for tool in list(w.mounted.values()):
            rule = ENGAGEMENTS.get(tool)
            obj = w.objects[tool]
            if rule is None or obj.tcp is None or tool in self.suspended:
                continue
            T_tcp = w.pose(tool) @ obj.tcp
            body = w.model.body(tool).id
            w.data.xfrc_applied[body] = 0.0
            if tool in w.engaged:
                part = w.engaged[tool]
                if not self._engages(tool, rule, part, T_tcp, slack=SLIP_SLACK, angle=False):
                    Tp = inv_T(w.pose(part)) @ T_tcp
                    LOG.debug(
                        "%s slipped off %s at t=%.2f: TCP at %s mm in the part",
                        tool,
                        part,
                        w.data.time,
                        np.round(Tp[:3, 3] * 1e3, 1),
                    )
                    self.disengage(tool)
                    continue
                # the jaw / blade drives the head: the part turns as much as the tool about its axis
                si, _ = w.seated[part]
                M = w.socket_pose(si)
                yaw = _yaw_in(M, T_tcp)
                delta = wrap(yaw - self.engaged_at[tool])
                if abs(delta) > 1e-6:
                    w.turn_seated(part, delta)
                    # the friction the turn overcomes loads the tool (and so the arm's joints)
                    w.data.xfrc_applied[body, 3:6] = -np.sign(delta) * w.friction.hinge * M[:3, 2]
                self.engaged_at[tool] = yaw
                continue
            for part in w.seated:
                if tool in self.targets and self.targets[tool] != part:
                    continue
                if self._engages(tool, rule, part, T_tcp):
                    w.engaged[tool] = part
                    LOG.debug("%s engaged %s at t=%.2f", tool, part, w.data.time)
                    si, _ = w.seated[part]
                    self.engaged_at[tool] = _yaw_in(w.socket_pose(si), T_tcp)
                    break

    def _engages(
        self,
        tool: str,
        rule: Engagement,
        part: str,
        T_base_tcp: FloatArray,
        slack: float = 1.0,
        angle: bool = True,
    ) -> bool:
        w = self.world
        if part not in self._extents:  # a part's solids never change; this runs every tick
            self._extents[part] = part_extent(w, part)
        _, top, _ = self._extents[part]
        T = inv_T(w.pose(part)) @ T_base_tcp
        if np.hypot(T[0, 3], T[1, 3]) > slack * rule.lateral:
            return False
        if abs((top - T[2, 3]) - rule.height) > slack * rule.height_tol:
            return False
        # the TCP's z points down the part axis; its x sets the blade / jaw angle
        if T[2, 2] > -np.cos(SEAT_TILT):
            return False
        order = w.objects[part].symmetry_order
        if order == 0 or not angle:
            return True
        order = max(order, 1)
        yaw = np.arctan2(T[1, 0], T[0, 0])
        return abs(wrap(yaw * order)) / order <= rule.angle_tol

    def disengage(self, tool: str | None = None) -> None:
        """Free an engaged tool (all tools when None)."""
        w = self.world
        for t in [tool] if tool is not None else list(w.engaged):
            w.engaged.pop(t, None)
            self.engaged_at.pop(t, None)
            w.data.xfrc_applied[w.model.body(t).id] = 0.0


def _yaw_in(T_base_frame: FloatArray, T_base_tcp: FloatArray) -> float:
    """Angle (rad) of the TCP's x axis about the frame's z axis."""
    T = inv_T(T_base_frame) @ T_base_tcp
    return float(np.arctan2(T[1, 0], T[0, 0]))


def arm_contact_force(world: World, arm: str) -> tuple[float, str]:
    """Largest normal force (N) on an arm link other than the hand, and the bodies in contact."""
    m, d = world.model, world.data
    if world.robot is None:
        return 0.0, ""
    link = world.arm_link_geoms(arm)
    ncon = d.ncon
    if ncon == 0:
        return 0.0, ""
    # this runs every control tick: pick the contacts touching an arm link in one numpy pass,
    # then visit them in order as a per-contact loop would (same maximum, same tie-break)
    geoms = d.contact.geom[:ncon]
    worst, what = 0.0, ""
    f = np.zeros(6)
    for i in np.flatnonzero(link[geoms].any(axis=1)).tolist():
        mujoco.mj_contactForce(m, d, i, f)
        if abs(float(f[0])) > worst:
            worst = abs(float(f[0]))
            g1, g2 = geoms[i]
            what = f"{m.body(m.geom_bodyid[g1]).name}/{m.body(m.geom_bodyid[g2]).name}"
    return worst, what
