"""Features of a multichannel signal and K-means vector quantisation into observation symbols."""

from __future__ import annotations

import numpy as np
from sklearn.cluster import KMeans

FEATURES: tuple[str, ...] = ("raw", "velocity")


def features(seq: np.ndarray, kind: str) -> np.ndarray:
    """(T,k) signal -> (T,k) features: the values, or first differences (velocity).

    The velocity of the first frame repeats the second's so the length stays T.
    """
    if kind == "raw":
        return seq
    if kind == "velocity":
        d = np.diff(seq, axis=0)
        return np.concatenate([d[:1], d], axis=0) if d.shape[0] else np.zeros_like(seq)
    raise ValueError(f"unknown features '{kind}'; known: {', '.join(FEATURES)}")


def fit_codebook(frames: np.ndarray, n_symbols: int, seed: int) -> np.ndarray:
    """K-means centres (n_symbols, d) of standardised frames (N,d)."""
    n_unique = np.unique(frames, axis=0).shape[0]
    k = min(n_symbols, n_unique)
    km = KMeans(n_clusters=k, n_init=4, random_state=seed).fit(frames)
    centers = km.cluster_centers_
    if k < n_symbols:  # too few distinct frames: the extra symbols are never the nearest
        far = np.full((n_symbols - k, frames.shape[1]), 1e6)
        centers = np.concatenate([centers, far])
    return np.asarray(centers, dtype=float)


def quantize(frames: np.ndarray, centers: np.ndarray, radius: np.ndarray | None = None) -> np.ndarray:
    """Nearest-centre symbol of each frame: (N,d) -> (N,) int.

    With `radius` (n_symbols,), a frame farther than its centre's radius is -1: unlike anything
    seen in training (scored with the emission floor, never -inf).
    """
    d2 = ((frames[:, None, :] - centers[None, :, :]) ** 2).sum(axis=2)
    sym = np.argmin(d2, axis=1)
    if radius is not None:
        far = np.sqrt(d2[np.arange(sym.shape[0]), sym]) > radius[sym]
        sym = np.where(far, -1, sym)
    return sym


def codebook_radius(frames: np.ndarray, centers: np.ndarray, percentile: float = 99.5) -> np.ndarray:
    """Per centre, a generous reach (2 x the `percentile` distance of its training frames)."""
    sym = quantize(frames, centers)
    d = np.sqrt(((frames - centers[sym]) ** 2).sum(axis=1))
    overall = float(np.percentile(d, percentile)) if d.size else 1.0
    out = np.full(centers.shape[0], 2.0 * overall)
    for k in range(centers.shape[0]):
        mine = d[sym == k]
        if mine.size >= 5:
            out[k] = 2.0 * float(np.percentile(mine, percentile))
    return np.maximum(out, 1e-6)
