"""The HMM forward algorithm in numpy, vectorised over many windows of one stream.

Scoring is ours rather than hmmlearn's so that (a) a saved model scores without hmmlearn's
objects and (b) the sliding-window spotting scores every window of a stream at once.
"""

from __future__ import annotations

import numpy as np


def sequence_loglik(log_b: np.ndarray, startprob: np.ndarray, transmat: np.ndarray) -> float:
    """log P(o_1..o_T | model) from per-frame emission log-likelihoods `log_b` (T,S)."""
    return float(window_logliks(log_b, startprob, transmat, log_b.shape[0])[0])


def window_logliks(
    log_b: np.ndarray, startprob: np.ndarray, transmat: np.ndarray, window: int, step: int = 1
) -> np.ndarray:
    """log-likelihood of every window of `window` frames (start every `step`): (n_windows,).

    log_b (T,S) per-frame emission log-likelihoods; scaled forward recursion run for all
    windows together, so the cost is window x n_windows x S^2 multiply-adds in numpy.
    """
    n_frames, _ = log_b.shape
    if window > n_frames:
        raise ValueError(f"window of {window} frames is longer than the {n_frames} frames given")
    starts = np.arange(0, n_frames - window + 1, step)
    # Per-frame scaling keeps exp() in range; the offsets are added back at the end.
    offset = log_b.max(axis=1)
    b = np.exp(log_b - offset[:, None])
    csum = np.concatenate([[0.0], np.cumsum(offset)])
    alpha = startprob[None, :] * b[starts]
    scale = alpha.sum(axis=1)
    with np.errstate(divide="ignore"):
        total = np.log(scale)
    alpha = alpha / np.maximum(scale, 1e-300)[:, None]
    for k in range(1, window):
        alpha = (alpha @ transmat) * b[starts + k]
        scale = alpha.sum(axis=1)
        with np.errstate(divide="ignore"):
            total = total + np.log(scale)
        alpha = alpha / np.maximum(scale, 1e-300)[:, None]
    return total + (csum[starts + window] - csum[starts])


#: Sequences scored together: bounds the padded (batch, T, S) arrays.
_BATCH_CELLS = 4_000_000


def sequence_logliks(log_bs: list[np.ndarray], startprob: np.ndarray, transmat: np.ndarray) -> np.ndarray:
    """log P(o | model) of many sequences at once: one scaled forward pass over a padded batch.

    log_bs: per sequence (T_i,S) emission log-likelihoods. Sequences are grouped by length so
    padding stays small; a sequence's recursion stops at its own end. Returns (N,).
    """
    n = len(log_bs)
    out = np.empty(n)
    if n == 0:
        return out
    n_states = startprob.shape[0]
    lengths = np.array([b.shape[0] for b in log_bs])
    order = np.argsort(lengths, kind="stable")
    i = 0
    while i < n:
        # A batch of similar lengths whose padded array stays under _BATCH_CELLS.
        j = i + 1
        while j < n and (j + 1 - i) * lengths[order[j]] * n_states <= _BATCH_CELLS:
            j += 1
        idx = order[i:j]
        out[idx] = _batch(log_bs, idx, lengths[idx], startprob, transmat)
        i = j
    return out


def _batch(log_bs: list[np.ndarray], idx: np.ndarray, lengths: np.ndarray,
           startprob: np.ndarray, transmat: np.ndarray) -> np.ndarray:
    t_max = int(lengths.max())
    n_states = startprob.shape[0]
    lb = np.zeros((idx.shape[0], t_max, n_states))
    for r, k in enumerate(idx):
        lb[r, : lengths[r]] = log_bs[k]
    offset = lb.max(axis=2)
    b = np.exp(lb - offset[:, :, None])
    total = np.where(np.arange(t_max)[None, :] < lengths[:, None], offset, 0.0).sum(axis=1)
    alpha = startprob[None, :] * b[:, 0]
    scale = alpha.sum(axis=1)
    with np.errstate(divide="ignore"):
        total = total + np.log(scale)
    alpha = alpha / np.maximum(scale, 1e-300)[:, None]
    for t in range(1, t_max):
        active = lengths > t
        nxt = (alpha @ transmat) * b[:, t]
        scale = np.where(active, nxt.sum(axis=1), 1.0)
        with np.errstate(divide="ignore"):
            total = total + np.log(scale)
        alpha = np.where(active[:, None], nxt / np.maximum(scale, 1e-300)[:, None], alpha)
    return total
