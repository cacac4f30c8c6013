"""Real-time action spotting on a continuous stream (paper 3.3.1, Fig. 5; 4.2).

Every window of 15 frames (step 1) is scored by every HMM in one vectorised forward pass; a
window whose per-frame log-likelihood is below every model's learned threshold is "no action"
(None). Each frame takes the decision of the window centred on it; runs shorter than
`min_frames` are absorbed by their longer neighbour, and each remaining run is a Segment.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from domains.errors import InputError

if TYPE_CHECKING:
    from learning.actions.bayes import ActionRecognizer


@dataclass(frozen=True)
class Segment:
    """A spotted span [start, end) of samples; action None = no action / missed.

    `posterior` is the mean posterior of `action` over the span's windows (for None: the share
    of its windows judged "no action"); `posteriors` the mean posterior of every action.
    """

    start: int
    end: int
    action: str | None
    posterior: float
    posteriors: dict[str, float] = field(default_factory=dict)


def frame_labels(decisions: np.ndarray, n_frames: int, window: int) -> np.ndarray:
    """Per-frame label index from per-window decisions: the window centred on the frame."""
    half = window // 2
    idx = np.clip(np.arange(n_frames) - half, 0, decisions.shape[0] - 1)
    return decisions[idx]


def _runs(labels: np.ndarray) -> list[list[int]]:
    """[[label, start, end], ...] runs of equal labels."""
    change = np.flatnonzero(np.diff(labels)) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [labels.shape[0]]])
    return [[int(labels[s]), int(s), int(e)] for s, e in zip(starts, ends, strict=True)]


def smooth_runs(labels: np.ndarray, min_frames: int) -> list[list[int]]:
    """Runs with those shorter than `min_frames` merged into a neighbour, shortest first."""
    runs = _runs(labels)
    while len(runs) > 1:
        lengths = [e - s for _, s, e in runs]
        i = int(np.argmin(lengths))
        if lengths[i] >= min_frames:
            break
        left = runs[i - 1] if i > 0 else None
        right = runs[i + 1] if i + 1 < len(runs) else None
        if left is not None and (right is None or left[2] - left[1] >= right[2] - right[1]):
            left[2] = runs[i][2]
        else:
            assert right is not None
            right[1] = runs[i][1]
        del runs[i]
        # Neighbours that now share a label become one run.
        merged: list[list[int]] = []
        for r in runs:
            if merged and merged[-1][0] == r[0]:
                merged[-1][2] = r[2]
            else:
                merged.append(r)
        runs = merged
    return runs


def spot(
    recognizer: ActionRecognizer,
    stream: Any,
    part_probs: Mapping[str, float] | None = None,
    tool_probs: Mapping[str | None, float] | None = None,
    *,
    window: int = 15,
    min_frames: int = 10,
) -> list[Segment]:
    """Segments of a SkeletonStream (or a (T,k) array) covering every sample."""
    angles = np.asarray(getattr(stream, "angles", stream), dtype=float)
    if angles.ndim != 2 or angles.shape[0] < window:
        raise InputError(
            f"stream of shape {angles.shape} is too short to spot: need at least {window} samples"
        )
    decisions, post = recognizer.window_decisions(angles, part_probs, tool_probs, window=window)
    n = angles.shape[0]
    labels = frame_labels(decisions, n, window)
    frame_post = frame_labels(np.arange(decisions.shape[0]), n, window)
    out = []
    for lab, s, e in smooth_runs(labels, min_frames):
        wins = frame_post[s:e]
        mean = post[wins].mean(axis=0)
        posts = {a: float(p) for a, p in zip(recognizer.labels, mean, strict=True)}
        if lab < 0:
            out.append(Segment(s, e, None, float(np.mean(decisions[wins] < 0)), posts))
        else:
            out.append(Segment(s, e, recognizer.labels[lab], float(mean[lab]), posts))
    return out


def segment_vote(decisions: np.ndarray, start: int, end: int, n_frames: int, window: int = 15) -> int:
    """Decision for the span [start, end): -1 (missed) when most frames were "no action",
    else the action most of its frames were given."""
    labels = frame_labels(decisions, n_frames, window)[start:end]
    found = labels[labels >= 0]
    if found.size * 2 <= labels.size:
        return -1
    values, counts = np.unique(found, return_counts=True)
    return int(values[np.argmax(counts)])
