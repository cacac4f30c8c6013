"""Time series in a bag: the demonstrator's joint angles (skeleton) and the turntable's angle."""

from __future__ import annotations

import math

import numpy as np

from domains.errors import BagError
from perception.bags.decoders import stamp_ns
from perception.bags.reader import Bag
from perception.skeleton import PAPER_CHANNELS, SkeletonError, SkeletonStream


def angle_track(bag: Bag, topic: str, clock: str) -> tuple[np.ndarray, np.ndarray]:
    """(times s, unwrapped angles rad) of the turntable angle topic."""
    ts, vals = [], []
    for _k, t, msg in bag.messages(topic):
        if hasattr(msg, "position"):
            if len(msg.position) == 0:
                continue
            v = float(msg.position[0])
        else:
            v = float(msg.data)
        ts.append((stamp_ns(msg, t, clock) - bag.start_ns) / 1e9)
        vals.append(v)
    if not ts:
        raise BagError(f"{topic}: no turntable angle in the topic")
    order = np.argsort(ts, kind="stable")
    return np.asarray(ts)[order], np.unwrap(np.asarray(vals)[order])


def angle_at(track: tuple[np.ndarray, np.ndarray] | None, t_s: float, k: int, n: int) -> float:
    """The turntable angle of the scan at ``t_s``, the ``k``-th of ``n`` in its window.

    Without an angle topic the views of a window are taken as equally spaced over one turn.
    """
    if track is None:
        return 2.0 * math.pi * k / n
    return float(np.mod(np.interp(t_s, track[0], track[1]), 2.0 * math.pi))


def skeleton_stream(b: Bag, topic: str, joints: tuple[str, ...] | None, clock: str, notes: list[str]) -> SkeletonStream:
    """The skeleton stream from JointState (by name) or Float*MultiArray (by position) messages."""
    times: list[float] = []
    rows: list[np.ndarray] = []
    names: tuple[str, ...] | None = joints
    skipped = 0
    for k, t, msg in b.messages(topic):
        if hasattr(msg, "position"):
            have = [str(n) for n in msg.name]
            pos = np.asarray(msg.position, dtype=float)
            if len(pos) != len(have):
                skipped += 1
                continue
            if names is None:
                names = PAPER_CHANNELS if all(c in have for c in PAPER_CHANNELS) else tuple(have)
                if not names:
                    raise BagError(f"{topic} message {k}: a JointState without joint names; give --joints")
            idx = {n: i for i, n in enumerate(have)}
            if any(n not in idx for n in names):
                skipped += 1
                continue
            rows.append(pos[[idx[n] for n in names]])
        else:
            data = np.asarray(msg.data, dtype=float)
            if names is None:
                raise BagError(f"{topic}: a multi-array stream has no joint names; give --joints")
            if data.size != len(names):
                raise BagError(f"{topic} message {k}: {data.size} values for {len(names)} joints ({', '.join(names)})")
            rows.append(data)
        times.append((stamp_ns(msg, t, clock) - b.start_ns) / 1e9)
    if not rows or names is None:
        wanted = f" with joints {', '.join(joints)}" if joints else ""
        raise BagError(f"{topic}: no skeleton sample{wanted} ({skipped} message(s) lacked a joint)")
    if skipped:
        notes.append(f"{topic}: {skipped} message(s) without every joint of {', '.join(names)} were skipped")
    order = np.argsort(np.asarray(times), kind="stable")
    ts, a = np.asarray(times)[order], np.vstack(rows)[order]
    keep = np.concatenate([np.diff(ts) > 0, [True]])  # of equal stamps the last sample wins
    if not keep.all():
        notes.append(f"{topic}: {int((~keep).sum())} sample(s) with a repeated time stamp dropped")
    try:
        return SkeletonStream(ts[keep], a[keep], names)
    except SkeletonError as err:
        raise BagError(f"{topic}: {err.message.removeprefix('skeleton stream: ')}") from None
