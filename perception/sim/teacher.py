"""A simulated kinesthetic teacher: a person guiding the robot's gripper through primitive actions.

Each demonstration is a (T, 8) array ``t, x, y, z, qw, qx, qy, qz`` (s, m) of the tool-centre
point (TCP) in the frame of the part acted on at its goal pose (paper 3.1 and 5: "the left
gripper's pose with respect to the bolt"). The TCP is the tool's working point for tool actions
(hammer face, screwdriver tip, wrench socket, saw blade, drill tip, planer sole, clamp pad) and
the carried part's own frame for inserting/aligning (the part is grasped overhead and does not
move in the gripper, the paper's assumptions). Its z axis points down along the approach. With
``T_tcp_gripper`` the gripper site pose is recorded instead (gripper = TCP @ T_tcp_gripper).

A motion is a list of keyframes (phase, position, orientation) joined by minimum-jerk blends
and slerp; every demonstration starts from a different random pose above the part, has its own
tempo and a smooth time warp, hand wobble that fades out as the tool reaches the part, and
sensor noise of a tracked marker.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation, Slerp

from domains.errors import InputError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class TeachGeometry:
    """Contact heights (m, z in the acted-on part's model frame) the motions aim at.

    The defaults are stand-ins; ``teach`` uses :meth:`from_catalogue` unless given one.
    """

    bolt_head_top: float = 0.050  # top face of the bolt head (hammer strikes it)
    bolt_head_height: float = 0.008  # the wrench socket covers it
    screw_head_top: float = 0.030  # screwdriver tip goes into the slot here
    screw_slot_depth: float = 0.002
    screw_advance: float = 0.0015  # how far a half turn drives the screw down
    nut_height: float = 0.008
    board_top: float = 0.020  # baseboard top surface (saw, drill, planer, clamp work here)
    board_edge_x: float = 0.10  # the edge the g-clamp grips

    @classmethod
    def from_catalogue(cls, catalogue: Any | None = None) -> TeachGeometry:
        """Heights from the catalogue geometry (bolt head, screw head and slot, nut, board)."""
        from domains.catalogue import load_catalogue

        cat = catalogue if catalogue is not None else load_catalogue()
        kw: dict[str, float] = {}
        if "bolt" in cat:
            bolt = cat.get("bolt")
            kw["bolt_head_top"] = float(bolt.bounds()[1][2])
            heads = [p for p in bolt.solids if p.shape == "box"]
            if heads:
                kw["bolt_head_height"] = float(heads[0].size[2])
        if "screw" in cat:
            screw = cat.get("screw")
            kw["screw_head_top"] = float(screw.bounds()[1][2])
            slots = [p for p in screw.holes if p.shape == "box"]
            if slots:
                kw["screw_slot_depth"] = float(slots[0].size[2])
        if "nut" in cat:
            lo, hi = cat.get("nut").bounds()
            kw["nut_height"] = float(hi[2] - lo[2])
        if "baseboard" in cat:
            lo, hi = cat.get("baseboard").bounds()
            kw["board_top"] = float(hi[2])
            kw["board_edge_x"] = float(hi[0])
        return cls(**kw)


@dataclass(frozen=True)
class Keyframe:
    """A TCP pose the hand passes through at ``phase`` in [0, 1]."""

    phase: float
    position: tuple[float, float, float]
    yaw: float = 0.0  # rad about the part's z axis
    tilt: tuple[float, float] = (0.0, 0.0)  # rad about the part's x, y axes (small)
    exact: bool = False  # contact keyframe: no hand wobble here
    linear: bool = False  # reached at constant speed (a working motion), else minimum jerk


@dataclass(frozen=True)
class Style:
    """One demonstration's randomness: initial pose, yaw about the part axis, tilt, tempo."""

    start: FloatArray  # (3,) m
    yaw: float  # rad
    tilt: tuple[float, float]
    duration: float  # s
    warp: float  # time-warp strength in [-0.2, 0.2]


def _down(yaw: float, tilt: tuple[float, float]) -> Rotation:
    """TCP orientation: z axis down (overhead), rotated by ``yaw`` about the part z, tilted."""
    return Rotation.from_euler("xyz", [tilt[0], tilt[1], yaw]) * Rotation.from_rotvec([np.pi, 0.0, 0.0])


def _approach(st: Style, pose: tuple[float, float, float], yaw: float, until: float) -> list[Keyframe]:
    """From the demo's random start to the pre-contact ``pose``/``yaw``, reached at ``until``."""
    s = st.start
    return [
        Keyframe(0.0, (float(s[0]), float(s[1]), float(s[2])), st.yaw, st.tilt),
        Keyframe(until, pose, yaw, exact=True),
    ]


# Every motion has at most three phases, like the paper's three Gaussians: a free approach to
# a pre-contact pose (minimum jerk), the working motion at constant speed, and for aligning and
# striking a short hold in contact. Repetitions (more strikes, turns, strokes) are the
# executor's job: it repeats the primitive until the postcondition holds (paper 5).


def _inserting(st: Style, g: TeachGeometry) -> list[Keyframe]:
    # carried part over the hole, straight down to its goal; a symmetric part: yaw stays loose
    yaw = 0.3 * st.yaw
    return _approach(st, (0.0, 0.0, 0.04), yaw, 0.45) + [
        Keyframe(1.0, (0.0, 0.0, 0.0), yaw, exact=True, linear=True),
    ]


def _aligning(st: Style, g: TeachGeometry) -> list[Keyframe]:
    # nut over the hole, lowered while turned to match its hex (yaw 0 at the goal), set down
    return _approach(st, (0.0, 0.0, 0.02), 0.5 * st.yaw, 0.45) + [
        Keyframe(0.85, (0.0, 0.0, 0.0), 0.0, exact=True, linear=True),
        Keyframe(1.0, (0.0, 0.0, 0.0), 0.0, exact=True),
    ]


def _hammering(st: Style, g: TeachGeometry) -> list[Keyframe]:
    # hammer raised above the head, one strike down on its top face, rest there; the hammer may
    # come from any direction about the bolt axis, so yaw and tilt stay the demo's own: loose
    # rotation, tight end position (Figs. 22-23)
    top = g.bolt_head_top
    return [
        Keyframe(0.0, tuple(float(x) for x in st.start), st.yaw, st.tilt),  # type: ignore[arg-type]
        Keyframe(0.50, (0.0, 0.0, top + 0.06), st.yaw, st.tilt, exact=True),
        Keyframe(0.75, (0.0, 0.0, top), st.yaw, st.tilt, exact=True, linear=True),
        Keyframe(1.0, (0.0, 0.0, top), st.yaw, st.tilt, exact=True),
    ]


def _wrenching(st: Style, g: TeachGeometry) -> list[Keyframe]:
    # socket over the head at -30 deg, turned 30 deg about the bolt axis to the goal angle (yaw 0)
    z = g.bolt_head_top - 0.5 * g.bolt_head_height
    return _approach(st, (0.0, 0.0, z), np.deg2rad(-30.0), 0.45) + [
        Keyframe(1.0, (0.0, 0.0, z), 0.0, exact=True, linear=True),
    ]


def _screwing(st: Style, g: TeachGeometry) -> list[Keyframe]:
    # tip into the slot at -90 deg, a half turn to +90 deg while the screw advances (the slot's
    # 180 deg symmetry makes the goal's yaw arbitrary; centring the turn on it keeps every
    # orientation within 90 deg of the mean, where the log map is well behaved)
    z_end = g.screw_head_top - g.screw_slot_depth
    z0 = z_end + g.screw_advance
    frames = _approach(st, (0.0, 0.0, z0), -0.5 * np.pi, 0.40)
    for k in range(1, 5):  # slerp takes the short way: key every 45 deg
        frames.append(
            Keyframe(0.40 + 0.15 * k, (0.0, 0.0, z0 - k / 4 * g.screw_advance), -0.5 * np.pi + k * np.pi / 4,
                     exact=True, linear=True)
        )
    return frames


def _stroke(st: Style, z0: float, z1: float, amp: float) -> list[Keyframe]:
    # onto the surface at -amp, one push stroke along x to +amp sinking from z0 to z1
    return _approach(st, (-amp, 0.0, z0), 0.0, 0.45) + [
        Keyframe(1.0, (amp, 0.0, z1), 0.0, exact=True, linear=True),
    ]


def _sawing(st: Style, g: TeachGeometry) -> list[Keyframe]:
    return _stroke(st, g.board_top, g.board_top - 0.003, 0.04)


def _rasping(st: Style, g: TeachGeometry) -> list[Keyframe]:
    return _stroke(st, g.board_top, g.board_top - 0.0005, 0.05)


def _drilling(st: Style, g: TeachGeometry) -> list[Keyframe]:
    # drill tip onto the mark, straight down 10 mm (the chuck's spin is the tool's own)
    top = g.board_top
    return _approach(st, (0.0, 0.0, top), st.yaw, 0.45) + [
        Keyframe(1.0, (0.0, 0.0, top - 0.010), st.yaw, exact=True, linear=True),
    ]


def _fixing(st: Style, g: TeachGeometry) -> list[Keyframe]:
    # clamp pad onto the board edge, a quarter turn of the clamp screw about its axis
    x, top = g.board_edge_x, g.board_top
    return _approach(st, (x, 0.0, top), -np.pi / 4, 0.45) + [
        Keyframe(1.0, (x, 0.0, top), np.pi / 4, exact=True, linear=True),
    ]


#: Motion model per action (by action name).
MOTIONS: dict[str, Callable[[Style, TeachGeometry], list[Keyframe]]] = {
    "inserting": _inserting,
    "hammering": _hammering,
    "wrenching": _wrenching,
    "aligning": _aligning,
    "screwing": _screwing,
    "sawing": _sawing,
    "drilling": _drilling,
    "rasping": _rasping,
    "fixing": _fixing,
}


def _min_jerk(tau: FloatArray) -> FloatArray:
    return np.asarray(10 * tau**3 - 15 * tau**4 + 6 * tau**5)


def _render(frames: list[Keyframe], u: FloatArray) -> tuple[FloatArray, Rotation, FloatArray]:
    """Positions (T, 3), orientations and a 0..1 'free hand' weight at phases ``u`` (T,)."""
    phases = np.array([f.phase for f in frames])
    pos = np.array([f.position for f in frames], dtype=float)
    rots = Rotation.concatenate([_down(f.yaw, f.tilt) for f in frames])
    free = np.array([0.0 if f.exact else 1.0 for f in frames])
    seg = np.clip(np.searchsorted(phases, u, side="right") - 1, 0, len(frames) - 2)
    tau = np.clip((u - phases[seg]) / np.maximum(phases[seg + 1] - phases[seg], 1e-9), 0.0, 1.0)
    lin = np.array([f.linear for f in frames])[seg + 1]
    b = np.where(lin, tau, _min_jerk(tau))
    p = pos[seg] + (pos[seg + 1] - pos[seg]) * b[:, None]
    w = free[seg] + (free[seg + 1] - free[seg]) * b
    # slerp on a fine uniform grid of the blended parameter (key times = keyframe indices)
    key = seg + b
    r = Slerp(np.arange(len(frames), dtype=float), rots)(key)
    return p, r, w


def teach(
    action: str,
    *,
    n_demos: int = 8,
    seed: int = 0,
    rate_hz: float = 50.0,
    geometry: TeachGeometry | None = None,
    T_tcp_gripper: FloatArray | None = None,
    noise_pos: float = 0.0005,
    noise_rot: float = np.deg2rad(0.5),
) -> list[FloatArray]:
    """``n_demos`` kinesthetic demonstrations of ``action``, each (T, 8) t,x,y,z,qw,qx,qy,qz (s, m).

    Poses are of the TCP (or, with ``T_tcp_gripper`` 4x4, of the gripper) in the acted-on part's
    goal frame; contact heights from ``geometry`` (default: the bundled catalogue); every demo
    starts from its own random pose; same seed, same demos.
    """
    if action not in MOTIONS:
        raise InputError(f"unknown action '{action}'; known: {', '.join(sorted(MOTIONS))}")
    if n_demos < 1:
        raise InputError(f"n_demos must be >= 1, got {n_demos}")
    if rate_hz <= 0:
        raise InputError(f"rate_hz must be > 0, got {rate_hz}")
    geom = geometry or TeachGeometry.from_catalogue()
    offset = None
    if T_tcp_gripper is not None:
        offset = np.asarray(T_tcp_gripper, dtype=float)
        if offset.shape != (4, 4):
            raise InputError(f"T_tcp_gripper must be 4x4, got {offset.shape}")
    rng = np.random.default_rng(seed)
    demos: list[FloatArray] = []
    for _ in range(n_demos):
        # start 12-22 cm above the part, up to 10 cm to the side, facing any way within +-60 deg
        radius, heading = rng.uniform(0.03, 0.10), rng.uniform(-np.pi, np.pi)
        start = np.array([radius * np.cos(heading), radius * np.sin(heading), rng.uniform(0.12, 0.22)])
        style = Style(
            start=start,
            yaw=float(rng.uniform(-np.pi / 3, np.pi / 3)),
            tilt=(float(rng.normal(0, 0.08)), float(rng.normal(0, 0.08))),
            duration=float(rng.uniform(2.5, 4.0)),
            warp=float(rng.uniform(-0.15, 0.15)),
        )
        frames = MOTIONS[action](style, geom)
        n = max(int(round(style.duration * rate_hz)) + 1, 2)
        t = np.linspace(0.0, style.duration, n)
        s = t / style.duration
        u = s + style.warp * s * (1.0 - s)  # monotone for |warp| < 1: the person's own tempo
        p, r, free = _render(frames, u)
        # hand wobble: a slow random sway, gone when the tool is in contact
        phase = rng.uniform(0, 2 * np.pi, 3)
        sway = 0.004 * np.sin(2 * np.pi * 0.8 * t[:, None] + phase[None, :]) * free[:, None]
        p = p + sway + rng.normal(0.0, noise_pos, p.shape)
        r = Rotation.from_rotvec(rng.normal(0.0, noise_rot, (n, 3))) * r
        if offset is not None:
            T = np.tile(np.eye(4), (n, 1, 1))
            T[:, :3, :3], T[:, :3, 3] = r.as_matrix(), p
            T = T @ offset[None]
            p, r = T[:, :3, 3], Rotation.from_matrix(T[:, :3, :3])
        q = r.as_quat()[:, [3, 0, 1, 2]]
        q *= np.where(q[:, :1] < 0, -1.0, 1.0)  # w >= 0, like most trackers
        demos.append(np.column_stack([t, p, q]))
    return demos
