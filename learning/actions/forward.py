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
