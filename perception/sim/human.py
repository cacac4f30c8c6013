"""A simulated human demonstrator: a kinematic right arm performing the nine assembly actions.

The arm is a shoulder (pitch, roll) and elbow (flexion = the tracker's "elbow yaw", forearm
pronation = "elbow roll") chain; each action is a hand path in task space near the work piece
plus a forearm-roll profile, solved by closed-form inverse kinematics, then corrupted like a
Kinect skeleton tracker (white noise of several degrees, slow drift, short glitches). Five
subjects differ in amplitude, tempo, posture, work height and tremor. Actions that move alike
are built alike (screwing/fixing turn the forearm, sawing/rasping stroke back and forth,
inserting/aligning reach down to the part) so recognising them from motion alone is hard.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from domains.errors import InputError
from domains.vocabulary import ACTIONS as VOCAB_ACTIONS
from domains.vocabulary import TOOL_FOR_ACTION
from perception.skeleton import PAPER_CHANNELS, SkeletonStream

#: Action labels, in the paper's table order, and the tool each uses.
ACTIONS: tuple[str, ...] = VOCAB_ACTIONS
ACTION_TOOL: dict[str, str | None] = dict(TOOL_FOR_ACTION)

#: Parts each action is done to, with how often the trainer does so (paper Table 4 + tools).
ACTION_PARTS: dict[str, dict[str, float]] = {
    "hammering": {"bolt": 0.8, "screw": 0.1, "nut": 0.1},
    "screwing": {"screw": 0.85, "bolt": 0.15},
    "wrenching": {"bolt": 0.6, "nut": 0.4},
    "sawing": {"baseboard": 1.0},
    "drilling": {"baseboard": 0.9, "nut": 0.1},
    "rasping": {"baseboard": 1.0},
    "fixing": {"baseboard": 1.0},
    "inserting": {"bolt": 0.5, "screw": 0.5},
    "aligning": {"nut": 0.85, "baseboard": 0.15},
}

UPPER_ARM_M = 0.30
FOREARM_M = 0.27
#: Hand position at rest (shoulder frame: x forward, y left, z up; metres).
REST_HAND = np.array([0.10, -0.06, -0.50])


@dataclass(frozen=True)
class SubjectStyle:
    """How one person moves: scales, offsets (rad), work-point shift (m), tremor."""

    amplitude: float
    tempo: float
    posture_rad: np.ndarray  # (4,) added to the angles
    work_shift_m: np.ndarray  # (3,) where this person holds the work piece
    tremor_rad: float
    tremor_hz: float


def subject_style(subject: int) -> SubjectStyle:
    """The fixed style of subject `subject` (any non-negative integer; the paper has five)."""
    if subject < 0:
        raise InputError(f"subject must be a non-negative integer, got {subject}")
    rng = np.random.default_rng([7103, subject])
    return SubjectStyle(
        amplitude=float(rng.uniform(0.85, 1.15)),
        tempo=float(rng.uniform(0.8, 1.25)),
        posture_rad=np.deg2rad(rng.normal(0.0, 3.0, size=4)),
        work_shift_m=rng.normal(0.0, [0.015, 0.015, 0.015]),
        tremor_rad=float(np.deg2rad(rng.uniform(0.5, 2.0))),
        tremor_hz=float(rng.uniform(4.0, 9.0)),
    )


@dataclass(frozen=True)
class SimulatedSession:
    """A continuous simulated demonstration: samples, angles (T,4) rad, labelled segments."""

    t: np.ndarray
    angles: np.ndarray
    names: tuple[str, ...]
    segments: tuple[tuple[int, int, str], ...]  # (start, end) sample indices, end exclusive

    @property
    def stream(self) -> SkeletonStream:
        """The session as a skeleton stream."""
        return SkeletonStream(self.t, self.angles, self.names)


# --------------------------------------------------------------------------------------------
# Kinematics


def arm_ik(hand: np.ndarray) -> np.ndarray:
    """Closed-form IK of the 3-DOF position chain: hand (T,3) m -> (pitch, roll, elbow) (T,3) rad.

    Shoulder pitch rotates about y, roll about x, elbow flexes the forearm forward; the humeral
    rotation is fixed, so a reachable hand position has one solution.
    """
    d = np.linalg.norm(hand, axis=1)
    d = np.clip(d, abs(UPPER_ARM_M - FOREARM_M) + 1e-3, UPPER_ARM_M + FOREARM_M - 1e-3)
    cos_e = (d**2 - UPPER_ARM_M**2 - FOREARM_M**2) / (2 * UPPER_ARM_M * FOREARM_M)
    elbow = np.arccos(np.clip(cos_e, -1.0, 1.0))
    scale = d / np.maximum(np.linalg.norm(hand, axis=1), 1e-9)
    p = hand * scale[:, None]
    vx = FOREARM_M * np.sin(elbow)
    vz = -UPPER_ARM_M - FOREARM_M * np.cos(elbow)
    roll = np.arcsin(np.clip(-p[:, 1] / vz, -1.0, 1.0))
    wx, wz = vx, np.cos(roll) * vz
    pitch = np.arctan2(p[:, 0], p[:, 2]) - np.arctan2(wx, wz)
    pitch = (pitch + np.pi) % (2 * np.pi) - np.pi
    return np.stack([pitch, roll, elbow], axis=1)


def arm_fk(q: np.ndarray) -> np.ndarray:
    """Forward kinematics of `arm_ik`'s chain: (T,3) (pitch, roll, elbow) rad -> hand (T,3) m."""
    pitch, roll, elbow = q[:, 0], q[:, 1], q[:, 2]
    vx = FOREARM_M * np.sin(elbow)
    vz = -UPPER_ARM_M - FOREARM_M * np.cos(elbow)
    wx, wy, wz = vx, -np.sin(roll) * vz, np.cos(roll) * vz
    px = np.cos(pitch) * wx + np.sin(pitch) * wz
    pz = -np.sin(pitch) * wx + np.cos(pitch) * wz
    return np.stack([px, wy, pz], axis=1)


# --------------------------------------------------------------------------------------------
# Action motions: hand path (T,3) relative to the work point, forearm roll (T,)


def _ratchet(phase: np.ndarray, sharp: float) -> np.ndarray:
    """A turn-and-regrip wave in [-1, 1]: slow turn, quicker return (sharp in (0,1))."""
    u = (phase / (2 * np.pi)) % 1.0
    return np.where(u < sharp, -1 + 2 * u / sharp, 1 - 2 * (u - sharp) / (1 - sharp))


def _motion(action: str, tau: np.ndarray, p: dict[str, float]) -> tuple[np.ndarray, np.ndarray]:
    """Hand offset (T,3) m and forearm roll (T,) rad for `action` at action time `tau` (s)."""
    a, f, ph = p["amp"], p["freq"], p["phase"]
    w = 2 * np.pi * f * tau + ph
    z = np.zeros_like(tau)
    dur = max(float(tau[-1]), 1e-6) if tau.size else 1.0
    prog = tau / dur  # 0 -> 1 over the action
    if action == "hammering":
        # Raise slowly, strike fast: a skewed wave in height with a small forward arc.
        s = _ratchet(w, 0.7)
        hand = np.stack([0.04 * a * s, z, 0.05 + 0.14 * a * (1 - s)], axis=1)
        roll = 0.1 + 0.05 * s
    elif action == "sawing":
        hand = np.stack([0.115 * a * np.sin(w), z - 0.02, 0.06 - 0.012 * a * np.cos(w)], axis=1)
        roll = 0.0 + 0.05 * np.sin(w)
    elif action == "rasping":
        # The planer strokes like the saw, a bit shorter and pressing down on the push.
        hand = np.stack(
            [0.095 * a * np.sin(w), z - 0.02, 0.055 - 0.02 * a * np.cos(w)], axis=1
        )
        roll = 0.1 + 0.05 * np.sin(w)
    elif action == "screwing":
        hand = np.stack(
            [0.006 * np.sin(w), 0.006 * np.cos(w), 0.09 - 0.02 * prog], axis=1
        )
        roll = 0.15 + 0.75 * a * _ratchet(w, 0.65)
    elif action == "fixing":
        # Turning the G-clamp's spindle: the same forearm turn, hand a little to the side.
        hand = np.stack(
            [0.008 * np.sin(w) - 0.02, 0.007 * np.cos(w) - 0.05, 0.055 - 0.01 * prog], axis=1
        )
        roll = 0.0 + 0.5 * a * _ratchet(w, 0.6)
    elif action == "wrenching":
        ang = 0.65 * a * np.sin(w)
        r = 0.18
        hand = np.stack([r * np.sin(ang), r * (1 - np.cos(ang)) - 0.05, z + 0.11], axis=1)
        roll = 0.2 + 0.25 * np.sin(w)
    elif action == "drilling":
        push = 0.03 * prog
        hand = np.stack(
            [0.06 - push + 0.004 * np.sin(w), 0.004 * np.sin(1.7 * w), 0.14 + 0.02 * a * np.sin(0.5 * w)],
            axis=1,
        )
        roll = -0.6 + 0.04 * np.sin(3.1 * w)
    elif action == "inserting":
        # Hold the part above the hole, lower it, push it in with small twists.
        down = 0.5 - 0.5 * np.cos(np.pi * np.clip(prog * 1.4, 0, 1))
        hand = np.stack(
            [0.006 * np.sin(w), 0.005 * np.cos(0.7 * w), 0.04 - 0.08 * a * down], axis=1
        )
        roll = 0.6 + 0.2 * a * np.sin(w) * down  # palm-down grasp of a small part
    elif action == "aligning":
        # Lower the part to the hole, then small lateral corrections and turns.
        down = 0.5 - 0.5 * np.cos(np.pi * np.clip(prog * 1.8, 0, 1))
        hand = np.stack(
            [
                0.02 * a * np.sin(w) * down,
                0.015 * a * np.sin(0.6 * w + 1.0) * down,
                0.04 - 0.055 * a * down,
            ],
            axis=1,
        )
        roll = 0.52 + 0.15 * a * np.sin(0.8 * w) * down
    else:  # pragma: no cover - guarded by _check_action
        raise InputError(f"unknown action '{action}'")
    return hand, roll


#: Typical frequency (Hz) and duration (s) of each action for an average subject.
_RHYTHM: dict[str, tuple[float, float]] = {
    "hammering": (1.4, 4.0),
    "screwing": (0.8, 5.0),
    "wrenching": (0.6, 5.0),
    "sawing": (1.2, 5.0),
    "drilling": (0.9, 4.5),
    "rasping": (1.05, 5.0),
    "fixing": (0.62, 5.0),
    "inserting": (1.2, 3.5),
    "aligning": (1.0, 3.5),
}

#: Where each action happens relative to the average work point (m): the part's place.
_WORK_POINT = np.array([0.34, -0.10, -0.30])


def _check_action(action: str) -> None:
    if action not in ACTION_TOOL:
        raise InputError(f"unknown action '{action}'; known: {', '.join(ACTIONS)}")


def _check_rate(rate_hz: float) -> None:
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        raise InputError(f"rate must be a positive number of Hz, got {rate_hz}")


def _action_params(action: str, style: SubjectStyle, rng: np.random.Generator) -> dict[str, float]:
    freq, dur = _RHYTHM[action]
    return {
        "amp": style.amplitude * float(rng.normal(1.0, 0.12)),
        "freq": freq * style.tempo * float(rng.normal(1.0, 0.10)),
        "phase": float(rng.uniform(0, 2 * np.pi)),
        "duration": dur / style.tempo * float(rng.uniform(0.8, 1.25)),
    }


def _clean_action(
    action: str, style: SubjectStyle, rng: np.random.Generator, rate_hz: float, work: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free (hand (T,3), roll (T,)) of one action instance."""
    params = _action_params(action, style, rng)
    n = max(int(round(params["duration"] * rate_hz)), 20)
    tau = np.arange(n) / rate_hz
    hand, roll = _motion(action, tau, params)
    return hand + work, roll


def _min_jerk(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)[:, None]
    s = 10 * s**3 - 15 * s**4 + 6 * s**5
    return a + (b - a) * s


def _idle(n: int, hand: np.ndarray, roll: float, rng: np.random.Generator, rate_hz: float):
    """A resting arm: slow sway (a few mm) around `hand`."""
    tau = np.arange(n) / rate_hz
    f = rng.uniform(0.1, 0.3, size=3)
    ph = rng.uniform(0, 2 * np.pi, size=3)
    sway = 0.01 * np.sin(2 * np.pi * f[None, :] * tau[:, None] + ph[None, :])
    return hand + sway, np.full(n, roll) + 0.03 * np.sin(2 * np.pi * 0.2 * tau + ph[0])


def _to_angles(
    hand: np.ndarray, roll: np.ndarray, style: SubjectStyle, rng: np.random.Generator, rate_hz: float
) -> np.ndarray:
    """IK + forearm roll + tremor + Kinect tracker noise -> (T,4) in PAPER_CHANNELS order."""
    q = arm_ik(hand)
    n = q.shape[0]
    t = np.arange(n) / rate_hz
    # Paper order: elbow roll, elbow yaw (flexion), shoulder roll, shoulder pitch.
    ang = np.stack([roll, q[:, 2], q[:, 1], q[:, 0]], axis=1) + style.posture_rad
    ph = rng.uniform(0, 2 * np.pi, size=4)
    ang = ang + style.tremor_rad * np.sin(2 * np.pi * style.tremor_hz * t[:, None] + ph)
    # Tracker: white noise (forearm roll is tracked worst), slow AR(1) drift, rare glitches.
    white = np.deg2rad(np.array([5.0, 3.0, 3.0, 3.0]))
    ang = ang + rng.normal(0.0, 1.0, size=(n, 4)) * white
    drift = np.zeros((n, 4))
    e = rng.normal(0.0, np.deg2rad(0.6), size=(n, 4))
    for i in range(1, n):  # AR(1) with ~1.5 s memory at 20 Hz
        drift[i] = 0.97 * drift[i - 1] + e[i]
    ang = ang + drift
    glitches = rng.random(n) < 0.01
    for g in np.flatnonzero(glitches):
        j = int(rng.integers(0, 4))
        ang[g : g + int(rng.integers(2, 5)), j] += np.deg2rad(rng.uniform(10, 20)) * rng.choice([-1, 1])
    return ang


def _rng(subject: int, seed: int, salt: int) -> np.random.Generator:
    return np.random.default_rng([int(seed), int(subject), salt])


def simulate_action(
    action: str, *, subject: int = 0, seed: int = 0, rate_hz: float = 20.0
) -> np.ndarray:
    """One noisy instance of `action` by `subject`: (T,4) angles rad (PAPER_CHANNELS order)."""
    _check_action(action)
    _check_rate(rate_hz)
    style = subject_style(subject)
    rng = _rng(subject, seed, 1 + ACTIONS.index(action))
    work = _WORK_POINT + style.work_shift_m + rng.normal(0.0, 0.015, size=3)
    hand, roll = _clean_action(action, style, rng, rate_hz, work)
    return _to_angles(hand, roll, style, rng, rate_hz)


def simulate_session(
    actions: Sequence[str], *, subject: int = 0, seed: int = 0, rate_hz: float = 20.0
) -> SimulatedSession:
    """A continuous demonstration: idle, then per action approach, action, retreat, idle."""
    for a in actions:
        _check_action(a)
    _check_rate(rate_hz)
    style = subject_style(subject)
    rng = _rng(subject, seed, 100)
    hands: list[np.ndarray] = []
    rolls: list[np.ndarray] = []
    segments: list[tuple[int, int, str]] = []
    cursor = 0

    def add(h: np.ndarray, r: np.ndarray) -> None:
        nonlocal cursor
        hands.append(h)
        rolls.append(r)
        cursor += h.shape[0]

    rest_roll = 0.0
    add(*_idle(int(rate_hz * rng.uniform(1.0, 2.5)), REST_HAND, rest_roll, rng, rate_hz))
    for action in actions:
        work = _WORK_POINT + style.work_shift_m + rng.normal(0.0, 0.015, size=3)
        hand, roll = _clean_action(action, style, rng, rate_hz, work)
        n_move = max(int(rate_hz * rng.uniform(0.7, 1.1)), 2)
        start_hand = hands[-1][-1]
        add(_min_jerk(start_hand, hand[0], n_move), np.linspace(rolls[-1][-1], roll[0], n_move))
        segments.append((cursor, cursor + hand.shape[0], action))
        add(hand, roll)
        add(_min_jerk(hand[-1], REST_HAND, n_move), np.linspace(roll[-1], rest_roll, n_move))
        add(*_idle(int(rate_hz * rng.uniform(1.0, 3.0)), REST_HAND, rest_roll, rng, rate_hz))
    hand_all = np.concatenate(hands)
    roll_all = np.concatenate(rolls)
    angles = _to_angles(hand_all, roll_all, style, rng, rate_hz)
    t = np.arange(angles.shape[0]) / rate_hz
    return SimulatedSession(t=t, angles=angles, names=PAPER_CHANNELS, segments=tuple(segments))


def simulate_task_sequences(
    n_tasks: int, *, seed: int = 0, actions_per_task: int = 6
) -> list[list[tuple[str, str, str | None]]]:
    """The trainer's object/action sequences: per task, (action, part, tool) per step."""
    rng = np.random.default_rng([seed, 4242])
    tasks = []
    for _ in range(n_tasks):
        steps = []
        for _ in range(actions_per_task):
            action = ACTIONS[int(rng.integers(len(ACTIONS)))]
            parts = ACTION_PARTS[action]
            names = list(parts)
            w = np.array([parts[k] for k in names])
            part = names[int(rng.choice(len(names), p=w / w.sum()))]
            steps.append((action, part, ACTION_TOOL[action]))
        tasks.append(steps)
    return tasks
