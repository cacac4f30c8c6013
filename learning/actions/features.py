"""What an HMM sees of a (T,k) signal: downsampled, standardised per sequence or not, values
and/or first differences.

The order is fixed: downsample (block means of `factor` frames), then per-sequence
standardisation (each channel of the sequence to mean 0, std 1, when asked), then the
features. The training set's per-channel statistics (applied afterwards, in the classifier)
are a separate, always-on step.
"""

from __future__ import annotations

import numpy as np

FEATURES: tuple[str, ...] = ("raw", "velocity", "both")
STANDARDISE: tuple[str, ...] = ("global", "sequence")
#: A channel whose spread is below this is constant: standardising it would only blow up noise.
_FLAT = 1e-9


def downsample(seq: np.ndarray, factor: int) -> np.ndarray:
    """(T,k) -> (ceil(T/factor), k): means of consecutive blocks of `factor` frames.

    Block means rather than picking every factor-th frame: they low-pass the signal first, so
    the kept frames do not alias. The last block may be shorter.
    """
    if factor <= 1:
        return seq
    n = seq.shape[0]
    idx = np.arange(0, n, factor)
    sums = np.add.reduceat(seq, idx, axis=0)
    counts = np.diff(np.append(idx, n))[:, None]
    return np.asarray(sums / counts, dtype=float)


def standardise_sequence(seq: np.ndarray) -> np.ndarray:
    """Each channel of one sequence to mean 0 and std 1 (a flat channel only centred)."""
    mean = seq.mean(axis=0)
    std = seq.std(axis=0)
    return np.asarray((seq - mean) / np.where(std > _FLAT, std, 1.0), dtype=float)


def features(seq: np.ndarray, kind: str) -> np.ndarray:
    """(T,k) signal -> (T,k) values, (T,k) first differences (velocity) or (T,2k) both.

    The velocity of the first frame repeats the second's so the length stays T.
    """
    if kind == "raw":
        return seq
    if kind not in FEATURES:
        raise ValueError(f"unknown features '{kind}'; known: {', '.join(FEATURES)}")
    d = np.diff(seq, axis=0)
    vel = np.concatenate([d[:1], d], axis=0) if d.shape[0] else np.zeros_like(seq)
    return vel if kind == "velocity" else np.concatenate([seq, vel], axis=1)


def prepare(seq: np.ndarray, kind: str, standardise: str, factor: int) -> np.ndarray:
    """The features of one sequence under a configuration (before the training statistics)."""
    x = downsample(seq, factor)
    if standardise == "sequence":
        x = standardise_sequence(x)
    return features(x, kind)


def downsample_factor(lengths: list[int], target: int) -> int:
    """The block size that brings the median training length to at most `target` frames."""
    median = float(np.median(lengths))
    return max(1, int(np.ceil(median / max(target, 1))))
