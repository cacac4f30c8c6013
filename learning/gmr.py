"""Gaussian mixture over (time, signal) and Gaussian Mixture Regression (Calinon's GMM/GMR).

The mixture is fitted with scikit-learn's EM; the regression (conditioning each joint Gaussian
on time and mixing the conditionals) is written here in numpy, because it is a few lines and the
``gmr`` library is not a dependency of PAD.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from sklearn.mixture import GaussianMixture
from threadpoolctl import threadpool_limits

from domains.errors import InputError

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Mixture:
    """A Gaussian mixture over (time, signal): column 0 is time (s), the rest the signal."""

    weights: FloatArray  # (K,)
    means: FloatArray  # (K, D)
    covariances: FloatArray  # (K, D, D)

    @property
    def n_components(self) -> int:
        """Number of Gaussians K."""
        return int(self.weights.shape[0])


def _slice_init(data: FloatArray, edges: FloatArray, reg: float) -> tuple[FloatArray, FloatArray]:
    """Means (K, D) and precisions (K, D, D) of the data in each time slice [edges_k, edges_k+1)."""
    t = data[:, 0]
    K, dim = len(edges) - 1, data.shape[1]
    means = np.empty((K, dim))
    precisions = np.empty((K, dim, dim))
    for k in range(K):
        hi = edges[k + 1] if k < K - 1 else np.inf
        sel = data[(t >= edges[k]) & (t < hi)]
        if sel.shape[0] < 2:  # degenerate time axis: fall back to all data
            sel = data
        means[k] = sel.mean(axis=0)
        precisions[k] = np.linalg.inv(np.cov(sel, rowvar=False) + np.eye(dim) * reg)
    return means, precisions


def _segment_edges(t_grid: FloatArray, signal: FloatArray, K: int) -> FloatArray | None:
    """Time edges of the best K-piece linear fit of ``signal`` (n, d) on ``t_grid`` (n,).

    Dynamic programming over the n grid points (n <= a few hundred), each piece >= 3 points.
    """
    n = t_grid.shape[0]
    if n < 3 * K:
        return None
    cost = np.full((n + 1, n + 1), np.inf)  # cost[i, j]: residual of a line through points i..j-1
    for i in range(n):
        for j in range(i + 3, n + 1):
            A = np.column_stack([t_grid[i:j], np.ones(j - i)])
            coef, *_ = np.linalg.lstsq(A, signal[i:j], rcond=None)
            cost[i, j] = float(np.sum((A @ coef - signal[i:j]) ** 2))
    best = np.full((K + 1, n + 1), np.inf)
    arg = np.zeros((K + 1, n + 1), dtype=int)
    best[0, 0] = 0.0
    for k in range(1, K + 1):
        for j in range(1, n + 1):
            c = best[k - 1, :j] + cost[:j, j]
            arg[k, j] = int(np.argmin(c))
            best[k, j] = c[arg[k, j]]
    if not np.isfinite(best[K, n]):
        return None
    cuts, j = [n], n
    for k in range(K, 0, -1):
        j = arg[k, j]
        cuts.append(j)
    cuts = cuts[::-1]
    return np.array([t_grid[c] if c < n else t_grid[-1] + 1.0 for c in cuts])


def _reproduction_error(mixture: Mixture, t_grid: FloatArray, target: FloatArray, scale: FloatArray) -> float:
    """Mean squared error of the GMR mean against ``target`` (n, d) in units of ``scale`` (n, d)."""
    mean, _ = regress(mixture, t_grid)
    return float(np.mean(((mean - target) / scale) ** 2))


def fit_mixture(
    data: FloatArray, n_components: int, *, seed: int = 0, reg_covar: float = 1e-8, n_restarts: int = 3
) -> Mixture:
    """EM fit of a full-covariance GMM on ``data`` (N, D), column 0 = time.

    EM is local, so it starts several times: time-based (Calinon's ``init_GMM_timeBased``:
    equal time slices), from the best K-piece linear segmentation of the per-time mean, and from
    ``n_restarts`` seeded k-means++ draws. When the rows share a time grid (normalised demos),
    the fit whose GMR mean reproduces the per-time mean of the data best, in units of the
    per-time spread, is kept (likelihood and plain squared error can both trade a miss at the
    tight end of a motion for a better free approach); otherwise the likeliest fit.
    """
    data = np.asarray(data, dtype=float)
    if data.ndim != 2 or data.shape[1] < 2:
        raise InputError(f"mixture data must be (N, D>=2) with time in column 0, got shape {data.shape}")
    if n_components < 1:
        raise InputError(f"n_components must be >= 1, got {n_components}")
    if data.shape[0] < 2 * n_components:
        raise InputError(
            f"{data.shape[0]} samples are too few for {n_components} Gaussians (need >= {2 * n_components})"
        )
    if not np.all(np.isfinite(data)):
        raise InputError("mixture data contains NaN or infinite values")
    t = data[:, 0]
    reg = max(reg_covar, 1e-10) * 10.0
    t_grid, inverse = np.unique(t, return_inverse=True)
    shared_grid = t_grid.shape[0] < data.shape[0] and t_grid.shape[0] >= 3
    inits = [_slice_init(data, np.linspace(t.min(), t.max(), n_components + 1), reg)]
    target: FloatArray | None = None
    scale: FloatArray | None = None
    if shared_grid:
        counts = np.bincount(inverse).astype(float)
        sums = np.stack([np.bincount(inverse, weights=data[:, j]) for j in range(1, data.shape[1])], axis=1)
        target = np.asarray(sums / counts[:, None], dtype=float)
        spread = np.maximum(data[:, 1:].std(axis=0), 1e-6)
        edges = _segment_edges(t_grid, target / spread, n_components)
        # errors count in units of the demos' own spread at that time: where they agree (the
        # constraint, e.g. the end of a strike) a miss weighs most
        second = np.stack([np.bincount(inverse, weights=data[:, j] ** 2) for j in range(1, data.shape[1])], axis=1)
        var_t = np.clip(second / counts[:, None] - target**2, 0.0, None)
        scale = np.sqrt(var_t) + 0.01 * spread[None, :] + 1e-5
        if edges is not None:
            inits.append(_slice_init(data, edges, reg))
    common: dict[str, object] = {
        "n_components": n_components, "covariance_type": "full", "reg_covar": reg_covar,
        "max_iter": 500, "tol": 1e-6, "random_state": seed,
    }
    models = [
        GaussianMixture(
            **common,  # type: ignore[arg-type]
            weights_init=np.full(n_components, 1.0 / n_components), means_init=m, precisions_init=P,
        )
        for m, P in inits
    ]
    models += [
        GaussianMixture(**common | {"random_state": seed + r}, init_params="k-means++")  # type: ignore[arg-type]
        for r in range(n_restarts)
    ]
    best: Mixture | None = None
    best_score = np.inf
    for gmm in models:
        # small matrices: BLAS threads only contend (6x slower on a loaded 2-core box); the
        # limit is scoped to this call and restored after it
        with threadpool_limits(limits=1):
            gmm.fit(data)
        mix = Mixture(
            weights=np.asarray(gmm.weights_, dtype=float).copy(),
            means=np.asarray(gmm.means_, dtype=float).copy(),
            covariances=np.asarray(gmm.covariances_, dtype=float).copy(),
        )
        if target is not None and scale is not None:
            score = _reproduction_error(mix, t_grid, target, scale)
        else:
            score = -float(gmm.score(data))
        if score < best_score - 1e-12:
            best, best_score = mix, score
    assert best is not None  # at least one model was fitted
    return best


def responsibilities(mixture: Mixture, times: FloatArray) -> FloatArray:
    """h_k(t): the weight of each Gaussian at each query time, (n, K), rows sum to 1."""
    t = np.asarray(times, dtype=float).reshape(-1)
    mu_t = mixture.means[:, 0]
    var_t = mixture.covariances[:, 0, 0]
    # log N(t; mu_k, var_k) + log pi_k, normalised with log-sum-exp for stability far from data
    logp = (
        -0.5 * (t[:, None] - mu_t[None, :]) ** 2 / var_t[None, :]
        - 0.5 * np.log(2.0 * np.pi * var_t[None, :])
        + np.log(mixture.weights[None, :])
    )
    logp -= logp.max(axis=1, keepdims=True)
    h = np.exp(logp)
    return np.asarray(h / h.sum(axis=1, keepdims=True), dtype=float)


def regress(mixture: Mixture, times: FloatArray) -> tuple[FloatArray, FloatArray]:
    """GMR: E[x | t] (n, D-1) and Cov[x | t] (n, D-1, D-1) at the query times (s).

    Each Gaussian is conditioned on time, mu_k(t) = mu_x + S_xt S_tt^-1 (t - mu_t),
    S_k = S_xx - S_xt S_tt^-1 S_tx, and the conditionals are mixed with h_k(t); the covariance
    is the mixture's total covariance sum_k h_k (S_k + mu_k mu_k^T) - mu mu^T.
    """
    t = np.asarray(times, dtype=float).reshape(-1)
    h = responsibilities(mixture, t)  # (n, K)
    mu_t = mixture.means[:, 0]  # (K,)
    mu_x = mixture.means[:, 1:]  # (K, d)
    s_tt = mixture.covariances[:, 0, 0]  # (K,)
    s_xt = mixture.covariances[:, 1:, 0]  # (K, d)
    s_xx = mixture.covariances[:, 1:, 1:]  # (K, d, d)
    gain = s_xt / s_tt[:, None]  # (K, d)
    cond_mu = mu_x[None, :, :] + gain[None, :, :] * (t[:, None, None] - mu_t[None, :, None])  # (n, K, d)
    cond_cov = s_xx - np.einsum("ki,kj->kij", gain, s_xt)  # (K, d, d)
    mean = np.einsum("nk,nkd->nd", h, cond_mu)
    second = np.einsum("nk,kij->nij", h, cond_cov) + np.einsum("nk,nki,nkj->nij", h, cond_mu, cond_mu)
    cov = second - np.einsum("ni,nj->nij", mean, mean)
    cov = 0.5 * (cov + np.transpose(cov, (0, 2, 1)))  # symmetric against round-off
    return mean, cov
