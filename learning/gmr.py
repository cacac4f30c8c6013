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


def fit_mixture(data: FloatArray, n_components: int, *, seed: int = 0, reg_covar: float = 1e-8) -> Mixture:
    """EM fit of a full-covariance GMM on ``data`` (N, D), column 0 = time.

    Initialised time-based (as Calinon's ``init_GMM_timeBased``): the time axis is cut into
    ``n_components`` equal slices and each slice's sample mean/covariance seeds one Gaussian, so
    every component covers a phase of the motion and the fit is deterministic.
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
    edges = np.linspace(t.min(), t.max(), n_components + 1)
    dim = data.shape[1]
    means = np.empty((n_components, dim))
    precisions = np.empty((n_components, dim, dim))
    for k in range(n_components):
        hi = edges[k + 1] if k < n_components - 1 else np.inf
        sel = data[(t >= edges[k]) & (t < hi)]
        if sel.shape[0] < 2:  # degenerate time axis: fall back to all data
            sel = data
        means[k] = sel.mean(axis=0)
        cov = np.cov(sel, rowvar=False) + np.eye(dim) * max(reg_covar, 1e-10) * 10.0
        precisions[k] = np.linalg.inv(cov)
    gmm = GaussianMixture(
        n_components=n_components,
        covariance_type="full",
        reg_covar=reg_covar,
        max_iter=500,
        tol=1e-6,
        random_state=seed,
        weights_init=np.full(n_components, 1.0 / n_components),
        means_init=means,
        precisions_init=precisions,
    )
    gmm.fit(data)
    return Mixture(
        weights=np.asarray(gmm.weights_, dtype=float).copy(),
        means=np.asarray(gmm.means_, dtype=float).copy(),
        covariances=np.asarray(gmm.covariances_, dtype=float).copy(),
    )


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
