"""From the action spotter's segments to a demonstration's actions (one per assembly step).

The spotter labels sliding windows of the skeleton stream; a demonstration has one action per
state model. :func:`spot_actions` turns the first into the second (see its docstring).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from domains.errors import InputError

#: Two spotted segments of one action closer than this (s) are one action.
MERGE_GAP_S = 1.0
#: Shortest action the spotter may report (s); shorter runs join a neighbour.
MIN_ACTION_S = 2.0


@dataclass(frozen=True)
class SpottedAction:
    """An action found in the skeleton stream: samples [start, end), label, posterior."""

    start: int
    end: int
    action: str
    confidence: float
    #: mean posterior of every action over the segment's windows (empty if unknown)
    posteriors: Mapping[str, float] = field(default_factory=dict)



def _merge(segs: Sequence[Any], rate: float) -> list[SpottedAction]:
    """Action segments (None dropped) with same-label neighbours closer than MERGE_GAP_S joined."""
    merged: list[SpottedAction] = []
    for s in segs:
        if s.action is None:
            continue
        post = dict(getattr(s, "posteriors", {}) or {})
        if merged and merged[-1].action == s.action and (s.start - merged[-1].end) / rate < MERGE_GAP_S:
            m = merged[-1]
            w0, w1 = m.end - m.start, s.end - s.start
            mixed = {a: (m.posteriors.get(a, 0.0) * w0 + post.get(a, 0.0) * w1) / (w0 + w1)
                     for a in set(m.posteriors) | set(post)}
            merged[-1] = SpottedAction(m.start, s.end, m.action,
                                       (m.confidence * w0 + s.posterior * w1) / (w0 + w1), mixed)
        else:
            merged.append(SpottedAction(s.start, s.end, s.action, float(s.posterior), post))
    return merged


def _blobs(segs: Sequence[Any], rate: float) -> list[SpottedAction]:
    """One action per run of action segments not parted by "no action" of MERGE_GAP_S or more.

    The label is the argmax of the run's length-weighted mean posteriors: where the spotter's
    MAP label flickers inside one movement (inserting and aligning move alike), the evidence of
    the whole movement decides.
    """
    runs: list[list[Any]] = []
    joined = False
    for s in segs:
        if s.action is None:
            # a short miss inside a movement does not part it; a rest between actions lasts longer
            joined = joined and (s.end - s.start) / rate < MERGE_GAP_S
            continue
        if joined:
            runs[-1].append(s)
        else:
            runs.append([s])
        joined = True
    out = []
    for run in runs:
        w = np.array([s.end - s.start for s in run], dtype=float)
        keys = sorted({a for s in run for a in (getattr(s, "posteriors", {}) or {})})
        if keys:
            mean = {a: float(sum(wi * (s.posteriors or {}).get(a, 0.0) for wi, s in zip(w, run, strict=True)) / w.sum())
                    for a in keys}
            label = max(mean, key=lambda a: mean[a])
            conf = mean[label]
        else:  # a spotter without posteriors: the label covering most of the run
            by: dict[str, float] = {}
            for wi, s in zip(w, run, strict=True):
                by[s.action] = by.get(s.action, 0.0) + wi
            label = max(by, key=lambda a: by[a])
            mean = {}
            conf = float(sum(wi * s.posterior for wi, s in zip(w, run, strict=True) if s.action == label) / by[label])
        out.append(SpottedAction(run[0].start, run[-1].end, label, conf, mean))
    return out


def _keep_strongest(acts: list[SpottedAction], n: int) -> list[SpottedAction]:
    """The n best supported (posterior x length) of `acts`, in temporal order."""
    acts = list(acts)
    while len(acts) > n:
        weakest = min(range(len(acts)), key=lambda i: acts[i].confidence * (acts[i].end - acts[i].start))
        del acts[weakest]
    return acts


def spot_actions(
    stream: Any,
    recognizer: Any,
    n_steps: int,
    part_probs: Mapping[str, float] | None = None,
    tool_probs: Mapping[str | None, float] | None = None,
) -> list[SpottedAction]:
    """The ``n_steps`` actions of a stream, in temporal order.

    The spotter marks rest and unexplained motion "no action"; each movement between two such
    spans is one action (:func:`_blobs`) when that gives at least ``n_steps`` of them (the
    weakest, posterior x length, dropped). Otherwise (a stream without rest between actions)
    label changes split movements: runs shorter than MIN_ACTION_S are merged into neighbours
    (shorter minimums, 1 s and 0.5 s, are tried when that leaves too few), same-label segments
    less than MERGE_GAP_S apart are one action, and the weakest are dropped.
    """
    rate = float(getattr(stream, "rate_hz", 20.0))
    found = 0
    for min_s in (MIN_ACTION_S, 1.0, 0.5):
        min_frames = max(int(round(min_s * rate)), 1)
        try:
            raw = recognizer.spot(stream, part_probs, tool_probs, min_frames=min_frames)
        except TypeError:  # a recogniser without the option
            raw = recognizer.spot(stream, part_probs, tool_probs)
        for acts in (_blobs(raw, rate), _merge(raw, rate)):
            found = max(found, len(acts))
            if len(acts) >= n_steps:
                return _keep_strongest(acts, n_steps)
    raise InputError(f"spotted {found} actions in the skeleton stream but the folder has {n_steps} state models")
