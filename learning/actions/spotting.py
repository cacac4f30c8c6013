"""Real-time action spotting on a continuous stream (paper 3.3.1, Fig. 5; 4.2).

Every window of 15 frames (step 1) is scored by every HMM in one vectorised forward pass; a
window whose per-frame log-likelihood is below every model's learned threshold is "no action"
(None). Each frame takes the decision of the window centred on it; frames where the arm rests
(:func:`rest_frames`) are "no action" too, whatever the HMMs say: models trained on actions
only score a still, noisy arm as well as a slow action, so the likelihood threshold alone never
fires between actions. Runs shorter than `min_frames` are absorbed by their longer neighbour,
and each remaining run is a Segment.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.ndimage import median_filter, uniform_filter1d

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


#: Joint angles are smoothed over this long (s) before judging rest: longer than tracker noise,
#: glitches and tremor, shorter than the shortest rest between actions.
REST_SMOOTH_S = 1.0
#: The rest posture is read from the stream's first and last this long (s): a demonstrator
#: starts and ends with the arm at rest.
REST_EDGE_S = 1.0
#: Rest and work postures must be this well separated (Fisher ratio of the two classes of
#: distance to the rest posture) for rest to be detected at all.
REST_SEPARATION = 4.0


def _otsu(d: np.ndarray, bins: int = 64) -> tuple[float, float]:
    """Otsu threshold of 1-D values and the Fisher ratio of the two classes it splits."""
    hist, edges = np.histogram(d, bins=bins)
    mids = (edges[:-1] + edges[1:]) / 2
    w0 = np.cumsum(hist)[:-1].astype(float)
    w1 = hist.sum() - w0
    m0 = np.cumsum(hist * mids)[:-1] / np.maximum(w0, 1)
    m1 = ((hist * mids).sum() - np.cumsum(hist * mids)[:-1]) / np.maximum(w1, 1)
    k = int(np.argmax(w0 * w1 * (m0 - m1) ** 2))
    thr = float(edges[k + 1])
    lo, hi = d[d <= thr], d[d > thr]
    if lo.size < 2 or hi.size < 2:
        return thr, 0.0
    return thr, float((hi.mean() - lo.mean()) ** 2 / (lo.var() + hi.var() + 1e-12))


def rest_frames(angles: np.ndarray, rate_hz: float = 20.0) -> np.ndarray:
    """(T,) bool: frames where the arm is at its rest posture (all False when none is seen).

    angles: (T,k) joint angles (rad). The rest posture is the median smoothed posture of the
    stream's first and last REST_EDGE_S; a frame rests when its smoothed posture is nearer it
    than the Otsu threshold of every frame's distance. Rest is detected only when the start and
    the end agree (both below the threshold), rest and work are well apart (REST_SEPARATION)
    and the arm moves less (median motion energy) near that posture than away from it: a stream that
    begins or ends mid-action gets no rest frames.
    """
    a = np.asarray(angles, dtype=float)
    n = a.shape[0]
    edge = max(int(round(REST_EDGE_S * rate_hz)), 1)
    if n < 4 * edge:
        return np.zeros(n, dtype=bool)
    # median first: tracker glitches are a few frames of 10-20 deg on one joint
    med = median_filter(a, size=(5, 1), mode="nearest")
    k = max(int(round(REST_SMOOTH_S * rate_hz)), 1)
    sm = uniform_filter1d(med, k, axis=0, mode="nearest")
    # motion energy: spread of the posture within the smoothing window (any frequency)
    energy = np.sqrt(np.maximum(uniform_filter1d(med**2, k, axis=0, mode="nearest") - sm**2, 0.0).sum(axis=1))
    first, last = np.median(sm[:edge], axis=0), np.median(sm[-edge:], axis=0)
    rest = np.median(np.concatenate([sm[:edge], sm[-edge:]]), axis=0)
    d = np.linalg.norm(sm - rest, axis=1)
    thr, separation = _otsu(d)
    near = d <= thr
    if (separation < REST_SEPARATION or near.all()
            or max(np.linalg.norm(first - rest), np.linalg.norm(last - rest)) > thr
            or np.median(energy[near]) >= np.median(energy[~near])):
        return np.zeros(n, dtype=bool)
    return np.asarray(near)


def rest_posture(angles: np.ndarray, rate_hz: float = 20.0) -> np.ndarray | None:
    """(k,) median posture of the stream's rest frames, or None when no rest is seen."""
    a = np.asarray(angles, dtype=float)
    rest = rest_frames(a, rate_hz)
    if not rest.any():
        return None
    return np.asarray(np.median(a[rest], axis=0))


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
    rate = float(getattr(stream, "rate_hz", 20.0))
    decisions, post = recognizer.window_decisions(angles, part_probs, tool_probs, window=window, rate_hz=rate)
    n = angles.shape[0]
    labels = frame_labels(decisions, n, window).copy()
    labels[rest_frames(angles, rate)] = -1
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


def segment_vote(
    decisions: np.ndarray, start: int, end: int, n_frames: int, window: int = 15,
    posteriors: np.ndarray | None = None,
) -> int:
    """Decision for the span [start, end): -1 (missed) when most frames were "no action",
    else the action most of its frames were given; with `posteriors` (n_windows, n_labels),
    the action of highest mean posterior over the frames judged an action (a soft vote: a
    frame that hesitates counts for less than one that is sure)."""
    labels = frame_labels(decisions, n_frames, window)[start:end]
    found = labels[labels >= 0]
    if found.size * 2 <= labels.size:
        return -1
    if posteriors is not None:
        wins = frame_labels(np.arange(decisions.shape[0]), n_frames, window)[start:end]
        return int(np.argmax(posteriors[wins[labels >= 0]].mean(axis=0)))
    values, counts = np.unique(found, return_counts=True)
    return int(values[np.argmax(counts)])
