"""One label's HMM: a data-driven start and hmmlearn's EM, restarted, best fit kept.

Every model starts so that each state owns part of the data (ergodic: K-means clusters of the
frames; left-right: equal time slices of each sequence) and EM is restarted from perturbed
copies of that start. Emissions are discrete (a symbol per frame from a shared codebook),
diagonal or full Gaussians. Emission probabilities are floored so an unseen symbol costs a
finite penalty, never -inf.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from typing import Any

import numpy as np
from sklearn.cluster import KMeans

from domains.errors import InputError
from learning.actions.forward import sequence_logliks
from learning.actions.quantize import quantize

#: Floor on every emission probability (discrete) before renormalising.
EMISSION_FLOOR = 1e-3
#: Floor on Gaussian variances, in standardised units.
MIN_COVAR = 1e-2
#: Frames' worth of prior on a Gaussian state's initial mean and covariance (see `_hmmlearn_model`).
PRIOR_WEIGHT = 1e-3


@dataclass(frozen=True)
class StateModel:
    """One label's HMM: start (S,), transitions (S,S) and the emission parameters.

    Exactly one of `emission` (S, n_symbols) or `means` (S,d) is set; `covars` is (S,d) for
    diagonal and (S,d,d) for full covariances.
    """

    startprob: np.ndarray
    transmat: np.ndarray
    emission: np.ndarray | None = None
    means: np.ndarray | None = None
    covars: np.ndarray | None = None

    @property
    def n_states(self) -> int:
        """Hidden states of the model."""
        return int(self.startprob.shape[0])


@dataclass(frozen=True)
class EMSettings:
    """What `fit_model` needs to know of the classifier's configuration."""

    n_states: int
    emission: str  # "discrete" | "gaussian"
    covariance: str  # "diag" | "full"
    topology: str  # "ergodic" | "left-right"
    n_symbols: int
    n_restarts: int
    n_iter: int
    paths: int = 1  # parallel left-right chains (left-right only)


def log_emission(z: np.ndarray, m: StateModel, symbols: np.ndarray | None = None,
                 centers: np.ndarray | None = None, radius: np.ndarray | None = None) -> np.ndarray:
    """Per-frame emission log-likelihoods (T,S) of standardised frames `z` (T,d)."""
    if m.emission is not None:
        if symbols is None:
            assert centers is not None
            symbols = quantize(z, centers, radius)
        # A frame unlike every training frame (-1) costs less than any seen symbol, finitely.
        return np.where(symbols[:, None] >= 0, np.log(m.emission[:, symbols].T), np.log(EMISSION_FLOOR / 2))
    assert m.means is not None and m.covars is not None
    d = z[:, None, :] - m.means[None, :, :]
    if m.covars.ndim == 2:
        var = m.covars
        return -0.5 * ((d**2 / var[None]).sum(axis=2) + np.log(2 * np.pi * var).sum(axis=1)[None])
    chol = np.linalg.cholesky(m.covars)  # (S,d,d), all states at once
    inv = np.linalg.inv(chol)  # L^-1: ||L^-1 (x - mu)||^2 is the Mahalanobis distance
    sol = np.einsum("sij,tsj->tsi", inv, d)
    logdet = 2.0 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
    return -0.5 * ((sol**2).sum(axis=2) + logdet[None, :] + z.shape[1] * np.log(2 * np.pi))


def total_loglik(z: list[np.ndarray], m: StateModel, symbols: list[np.ndarray] | None,
                 centers: np.ndarray | None, radius: np.ndarray | None) -> float:
    """Sum over sequences of log P(sequence | m)."""
    return float(sequence_logliks(split_emission(z, m, symbols, centers, radius), m.startprob, m.transmat).sum())


def split_emission(z: list[np.ndarray], m: StateModel, symbols: list[np.ndarray] | None,
                   centers: np.ndarray | None, radius: np.ndarray | None) -> list[np.ndarray]:
    """Per sequence (T_i,S) emission log-likelihoods, computed on all frames at once."""
    cuts = np.cumsum([x.shape[0] for x in z])[:-1]
    frames = np.concatenate(z)
    sym = None if symbols is None else np.concatenate(symbols)
    return np.split(log_emission(frames, m, sym, centers, radius), cuts)


def fit_model(z: list[np.ndarray], cfg: EMSettings, seed: int,
              centers: np.ndarray | None = None) -> StateModel:
    """EM from a data-driven start, restarted from perturbed copies; best log-likelihood kept.

    z: the label's standardised sequences; centers: the codebook (discrete emissions).
    """
    logging.getLogger("hmmlearn").setLevel(logging.ERROR)  # convergence chatter
    lengths = [x.shape[0] for x in z]
    cap = min(lengths) if cfg.topology == "ergodic" else int(np.median(lengths))
    n_states = max(1, min(cfg.n_states, cap))
    sym = None
    if cfg.emission == "discrete":
        if centers is None:
            raise InputError("discrete emissions need the codebook's centres")
        sym = [quantize(x, centers) for x in z]
    best: tuple[float, StateModel] | None = None
    for r in range(cfg.n_restarts):
        rng = np.random.default_rng([seed, r])
        if cfg.topology == "left-right" and cfg.paths > 1:
            start, trans, assign = parallel_paths(z, n_states, cfg.paths, rng, perturb=r > 0)
        else:
            start, trans, assign = initial_state(z, n_states, cfg.topology, rng, perturb=r > 0)
        model = _hmmlearn_model(z, sym, cfg, start.shape[0], start, trans, assign, rng)
        data = np.concatenate(sym)[:, None] if sym is not None else np.concatenate(z)
        try:
            model.fit(data, lengths)
        except (ValueError, np.linalg.LinAlgError):  # a degenerate restart (a state lost all mass): skip it
            continue
        cand = _from_hmmlearn(model, cfg)
        score = total_loglik(z, cand, sym, centers, None)
        if np.isfinite(score) and (best is None or score > best[0]):
            best = (score, cand)
    if best is None:
        raise InputError("EM failed on every restart; the training data may be degenerate")
    return best[1]


def _hmmlearn_model(z: list[np.ndarray], sym: list[np.ndarray] | None, cfg: EMSettings, n_states: int,
                    start: np.ndarray, trans: np.ndarray, assign: np.ndarray,
                    rng: np.random.Generator) -> Any:
    """An hmmlearn model initialised from the state assignment (no random init of its own)."""
    from hmmlearn import hmm

    if sym is not None:
        s_all = np.concatenate(sym)
        emis = np.full((n_states, cfg.n_symbols), 0.5)
        np.add.at(emis, (assign, s_all), 1.0)
        emis /= emis.sum(axis=1, keepdims=True)
        model: Any = hmm.CategoricalHMM(
            n_components=n_states, n_features=cfg.n_symbols, emissionprob_prior=1.1, n_iter=cfg.n_iter,
            random_state=int(rng.integers(2**31)), init_params="", params="ste", implementation="scaling",
        )
        model.emissionprob_ = emis
    else:
        x_all = np.concatenate(z)
        means = np.stack([x_all[assign == s].mean(axis=0) if np.any(assign == s) else x_all.mean(axis=0)
                          for s in range(n_states)])
        # A sliver of prior weight on the initial means and covariances: a state EM empties
        # (a chain no sequence takes any more) keeps finite parameters instead of 0/0 = NaN,
        # which would poison every other state's likelihood; states with frames hardly move.
        dims = x_all.shape[1]
        matrix = cfg.covariance in ("full", "tied")
        model = hmm.GaussianHMM(
            n_components=n_states, covariance_type=cfg.covariance, min_covar=MIN_COVAR, n_iter=cfg.n_iter,
            means_prior=means, means_weight=PRIOR_WEIGHT,
            covars_prior=PRIOR_WEIGHT * MIN_COVAR * np.eye(dims) if matrix else 1e-2,
            covars_weight=(dims if matrix else 1) + PRIOR_WEIGHT,
            random_state=int(rng.integers(2**31)), init_params="", params="stmc", implementation="scaling",
        )
        model.means_ = means
        model.covars_ = _initial_covars(x_all, assign, n_states, cfg.covariance)
    model.startprob_ = start
    model.transmat_ = trans
    return model


def _initial_covars(x: np.ndarray, assign: np.ndarray, n_states: int, kind: str) -> np.ndarray:
    """Per-state covariance of its frames; the pooled one where a state owns too few frames."""
    c = _raw_covars(x, assign, n_states, kind)
    if c.ndim == 1 or kind == "diag":
        return c
    flat = c.reshape(-1, c.shape[-2], c.shape[-1])
    w, v = np.linalg.eigh(0.5 * (flat + flat.transpose(0, 2, 1)))
    return np.einsum("sij,sj,skj->sik", v, np.maximum(w, MIN_COVAR), v).reshape(c.shape)


def _raw_covars(x: np.ndarray, assign: np.ndarray, n_states: int, kind: str) -> np.ndarray:
    dim = x.shape[1]
    if kind == "tied":
        return np.cov(x, rowvar=False).reshape(dim, dim) + MIN_COVAR * np.eye(dim)
    if kind == "diag":
        return np.stack([np.maximum(x[assign == s].var(axis=0) if np.sum(assign == s) > 1 else x.var(axis=0),
                                    MIN_COVAR) for s in range(n_states)])
    pooled = np.cov(x, rowvar=False).reshape(dim, dim) + MIN_COVAR * np.eye(dim)
    out = []
    for s in range(n_states):
        mine = x[assign == s]
        c = np.cov(mine, rowvar=False).reshape(dim, dim) + MIN_COVAR * np.eye(dim) if mine.shape[0] > dim else pooled
        out.append(c)
    return np.stack(out)


def initial_state(z: list[np.ndarray], n_states: int, topology: str, rng: np.random.Generator,
                  *, perturb: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start, transitions and a state per frame such that every state owns some frames."""
    if topology == "left-right":
        # Bakis (stay, next, or skip one), each sequence cut in n_states equal time slices; the
        # transitions are counted on that segmentation (plus a little of every allowed move),
        # so a state's expected duration starts at the slices' length.
        slices = [np.minimum((np.arange(x.shape[0]) * n_states) // x.shape[0], n_states - 1) for x in z]
        counts = np.zeros((n_states, n_states))
        for i in range(n_states):
            for j, w in ((i, 0.5), (i + 1, 0.5), (i + 2, 0.25)):
                if j < n_states:
                    counts[i, j] = w
        for a in slices:
            np.add.at(counts, (a[:-1], a[1:]), 1.0)
        trans = counts / counts.sum(axis=1, keepdims=True)
        start = np.zeros(n_states)
        start[0] = 1.0
        assign = np.concatenate(slices)
    else:
        trans = np.full((n_states, n_states), 0.2 / max(n_states - 1, 1))
        np.fill_diagonal(trans, 0.8 if n_states > 1 else 1.0)
        start = np.full(n_states, 1.0 / n_states)
        x_all = np.concatenate(z)
        k = min(n_states, np.unique(x_all, axis=0).shape[0])
        km = KMeans(n_clusters=k, n_init=2, random_state=int(rng.integers(2**31))).fit(x_all)
        assign = km.labels_.copy()
        if k < n_states:  # give the spare states frames of their own
            spare = rng.choice(x_all.shape[0], size=n_states - k, replace=False)
            assign[spare] = np.arange(k, n_states)
    if perturb:
        mask = trans > 0
        trans = np.where(mask, trans * rng.uniform(0.5, 1.5, size=trans.shape), 0.0)
        trans /= trans.sum(axis=1, keepdims=True)
        flip = rng.random(assign.shape[0]) < 0.1
        if topology == "ergodic":
            assign = np.where(flip, rng.integers(0, n_states, size=assign.shape[0]), assign)
    return start, trans, assign


def _resampled(x: np.ndarray, n: int) -> np.ndarray:
    """(T,d) -> (n,d) by linear interpolation over normalised time."""
    src = np.linspace(0.0, 1.0, x.shape[0])
    dst = np.linspace(0.0, 1.0, n)
    return np.stack([np.interp(dst, src, x[:, j]) for j in range(x.shape[1])], axis=1)


def parallel_paths(z: list[np.ndarray], n_states: int, paths: int, rng: np.random.Generator,
                   *, perturb: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`paths` left-right chains of `n_states` side by side: a mixture of templates.

    A label performed in distinct ways (two kinds of day, two ways of drawing a gesture) is
    one chain per way: the sequences are clustered (K-means on each resampled to a common
    length) and each cluster is time-sliced into its own chain. EM never links two chains.
    """
    paths = max(1, min(paths, len(z)))
    shapes = np.stack([_resampled(x, 16).ravel() for x in z])
    group = KMeans(n_clusters=paths, n_init=4, random_state=int(rng.integers(2**31))).fit(shapes).labels_
    blocks = [initial_state([x for x, g in zip(z, group, strict=True) if g == p], n_states, "left-right", rng,
                            perturb=perturb) for p in range(paths)]
    total = paths * n_states
    trans = np.zeros((total, total))
    start = np.zeros(total)
    for p, (_, tr, _) in enumerate(blocks):
        trans[p * n_states:(p + 1) * n_states, p * n_states:(p + 1) * n_states] = tr
        start[p * n_states] = np.mean(group == p)
    parts = {p: iter(np.split(blocks[p][2], np.cumsum([x.shape[0] for x, g in zip(z, group, strict=True)
                                                       if g == p])[:-1])) for p in range(paths)}
    assign = np.concatenate([next(parts[g]) + g * n_states for g in group])
    return start, trans, assign


def _from_hmmlearn(model: Any, cfg: EMSettings) -> StateModel:
    start = np.asarray(model.startprob_, dtype=float)
    trans = np.asarray(model.transmat_, dtype=float)
    # A state EM never left stays well-defined: rows of zeros become self-loops.
    bad = ~np.isfinite(trans).all(axis=1) | (trans.sum(axis=1) <= 0)
    trans[bad] = 0.0
    trans[bad, np.flatnonzero(bad)] = 1.0
    trans /= trans.sum(axis=1, keepdims=True)
    if cfg.emission == "discrete":
        e = np.nan_to_num(np.asarray(model.emissionprob_, dtype=float), nan=0.0)
        e = (e + EMISSION_FLOOR) / (e + EMISSION_FLOOR).sum(axis=1, keepdims=True)
        return StateModel(start, trans, emission=e)
    covars = np.asarray(model.covars_, dtype=float)  # hmmlearn returns (S,d,d) for every type
    if cfg.covariance == "tied" and covars.ndim == 2:
        covars = np.repeat(covars[None], start.shape[0], axis=0)
    if covars.ndim == 3 and cfg.covariance != "diag":
        # EM's covariances can lose definiteness to rounding (collinear frames in a state):
        # eigenvalues are clamped at the variance floor, so every state scores finitely.
        w, v = np.linalg.eigh(0.5 * (covars + covars.transpose(0, 2, 1)))
        covars = np.einsum("sij,sj,skj->sik", v, np.maximum(w, MIN_COVAR), v)
    if cfg.covariance == "diag":
        covars = np.diagonal(covars, axis1=1, axis2=2).copy() if covars.ndim == 3 else covars
    return StateModel(start, trans, means=np.asarray(model.means_, dtype=float), covars=covars)
