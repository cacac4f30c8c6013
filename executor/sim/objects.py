"""The executor's view of catalogue objects: solids, markers, grasps, tool frames, and the holes
of fixed objects as sockets (a part sits in one once it is released in the hole)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from domains.catalogue import ObjectSpec
from domains.errors import ExecutionError
from domains.se3 import FloatArray
from executor.sim.geometry import Solid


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


def _volume(kind: str, size: tuple[float, ...]) -> float:
    if kind == "box":
        return 8.0 * size[0] * size[1] * size[2]
    return float(np.pi * size[0] ** 2 * 2.0 * size[1])
