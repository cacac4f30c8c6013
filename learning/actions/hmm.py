"""One HMM per label over multichannel sequences (paper 3.3.1), trained with hmmlearn's EM.

Works on any signal: sequences are (T,k) arrays with any k and length. What a model sees of a
sequence (`features.prepare`: optional downsampling, per-sequence standardisation, values and/or
velocities) is standardised with the training statistics; `discrete` emissions quantise the
frames with K-means into `n_symbols` symbols, `gaussian` ones use diagonal or full Gaussians.

Every setting left at None is chosen on the training data by stratified cross-validation
(`learning.actions.select`) when `fit` runs; a setting given is kept. `HMMClassifier.paper()`
is the paper's configuration, fixed in full.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from threadpoolctl import threadpool_limits

from domains.errors import InputError
from learning.actions.cv import CV_RESTARTS
from learning.actions.em import EMSettings, StateModel, fit_model, log_emission, split_emission
from learning.actions.features import FEATURES, STANDARDISE, downsample_factor, prepare
from learning.actions.forward import sequence_logliks, window_logliks
from learning.actions.quantize import codebook_radius, fit_codebook, quantize

if TYPE_CHECKING:
    from learning.actions.select import Selection

EMISSIONS = ("discrete", "gaussian")
COVARIANCES = ("diag", "full", "tied")
TOPOLOGIES = ("ergodic", "left-right")
#: The settings `fit` chooses when they are left at None, in the constructor's terms.
SETTINGS = ("topology", "paths", "n_states", "emission", "covariance", "n_symbols", "features", "standardise",
            "resample")
#: Spotting window of the paper (frames) used to learn the "no action" thresholds.
SPOT_WINDOW = 15
#: A window does not look like an action when its per-frame log-likelihood is below this
#: percentile of the model's own training windows minus (median - that percentile).
THRESHOLD_PERCENTILE = 0.1


class ModelFileError(InputError):
    """A saved model folder is missing, malformed or inconsistent."""


def check_sequences(sequences: Sequence[Any], *, min_len: int = 2) -> list[np.ndarray]:
    """(T,k) float arrays, finite, at least `min_len` frames, one channel count; InputError else."""
    if isinstance(sequences, np.ndarray) and sequences.ndim == 2:
        sequences = [sequences]
    seqs = []
    for i, s in enumerate(sequences):
        a = np.asarray(s, dtype=float)
        if a.ndim == 1:
            a = a[:, None]
        if a.ndim != 2:
            raise InputError(f"sequence {i}: expected a (T,k) array, got shape {a.shape}")
        if a.shape[0] == 0:
            raise InputError(f"sequence {i}: empty (no frames)")
        if a.shape[0] < min_len:
            raise InputError(f"sequence {i}: too short ({a.shape[0]} frame; need >= {min_len})")
        if not np.all(np.isfinite(a)):
            raise InputError(f"sequence {i}: contains NaN or infinite values")
        seqs.append(a)
    if not seqs:
        raise InputError("no sequences given")
    k = {s.shape[1] for s in seqs}
    if len(k) > 1:
        raise InputError(f"sequences have different numbers of channels: {sorted(k)}")
    return seqs


#: What a setting that does not apply is set to (it changes nothing): the codebook size of a
#: Gaussian model, the covariance of a discrete one, the paths of an ergodic one.
NEUTRAL = {"n_symbols": 8, "covariance": "diag", "paths": 1}


def canonical(cfg: dict[str, Any]) -> dict[str, Any]:
    """`cfg` with the settings that do not apply to it at their NEUTRAL values."""
    out = dict(cfg)
    if out.get("emission") == "gaussian":
        out["n_symbols"] = NEUTRAL["n_symbols"]
    if out.get("emission") == "discrete":
        out["covariance"] = NEUTRAL["covariance"]
    if out.get("topology") == "ergodic":
        out["paths"] = NEUTRAL["paths"]
    return out


def _check_choice(name: str, value: Any, known: tuple[str, ...]) -> None:
    if value is not None and value not in known:
        raise InputError(f"unknown {name} '{value}'; known: {', '.join(known)}")


def _fit_member(payload: tuple[HMMClassifier, list[np.ndarray], list[str]]) -> HMMClassifier:
    """Worker: fit one further member of a model average (fixed settings, no calibration)."""
    clf, seqs, labels = payload
    with threadpool_limits(limits=1, user_api="blas"):
        return clf._fit_fixed(seqs, labels, calibrate=False, windows=False)


class HMMClassifier:
    """One HMM per label; classify a sequence by the label whose model explains it best.

    Settings (None = chosen by cross-validation on the training data in `fit`):
    `topology` ergodic | left-right; `n_states`; `emission` discrete | gaussian; `covariance`
    diag | full (gaussian); `n_symbols` (discrete codebook size); `features` raw | velocity |
    both; `standardise` global (training statistics only) | sequence (each sequence's channels
    to mean 0, std 1 first); `resample`: block-average frames so the median training sequence
    has at most this many (0 keeps every frame). `workers`: processes for the selection
    (default: up to 2).
    """

    def __init__(
        self,
        n_states: int | None = None,
        n_symbols: int | None = None,
        emission: str | None = None,
        topology: str | None = None,
        features: str | None = None,
        seed: int = 0,
        *,
        covariance: str | None = None,
        standardise: str | None = None,
        resample: int | None = None,
        paths: int | None = None,
        members: int | None = None,
        n_restarts: int = 3,
        n_iter: int = 30,
        workers: int | None = None,
    ) -> None:
        _check_choice("emission", emission, EMISSIONS)
        _check_choice("topology", topology, TOPOLOGIES)
        _check_choice("features", features, FEATURES)
        _check_choice("covariance", covariance, COVARIANCES)
        _check_choice("standardise", standardise, STANDARDISE)
        for name, value, low in (("n_states", n_states, 1), ("n_symbols", n_symbols, 2), ("resample", resample, 0), ("paths", paths, 1),
                                 ("members", members, 1), ("n_restarts", n_restarts, 1), ("n_iter", n_iter, 1), ("workers", workers, 1)):
            if value is not None and (isinstance(value, bool) or int(value) != value or int(value) < low):
                raise InputError(f"{name} must be an integer >= {low}; got {value!r}")
        if paths is not None and paths > 1 and topology == "ergodic":
            raise InputError(f"paths={paths} needs topology='left-right' (parallel left-right chains)")
        self.n_states = None if n_states is None else int(n_states)
        self.n_symbols = None if n_symbols is None else int(n_symbols)
        self.emission = emission
        self.topology = topology
        self.features = features
        self.covariance = covariance
        self.standardise = standardise
        self.resample = None if resample is None else int(resample)
        self.paths = None if paths is None else int(paths)
        #: how many of the best CV configurations are averaged (None: chosen by CV in the auto mode)
        self.members = None if members is None else int(members)
        self.seed = int(seed)
        self.n_restarts = int(n_restarts)
        self.n_iter = int(n_iter)
        self.workers = None if workers is None else int(workers)
        for k, v in canonical({k: getattr(self, k) for k in SETTINGS}).items():
            if getattr(self, k) is None:
                setattr(self, k, v)  # a setting that does not apply: nothing to choose
        #: the settings given to the constructor (the rest are chosen by `fit`)
        self.fixed: dict[str, Any] = {k: getattr(self, k) for k in SETTINGS if getattr(self, k) is not None}
        if not self.auto and (self.members or 1) > 1:
            raise InputError(f"members={self.members} averages the best configurations the search finds; "
                             "leave some setting to choose")
        #: the further members of a model average (fitted classifiers, next best CV first)
        self.ensemble: list[HMMClassifier] = []
        self.selection: Selection | None = None
        self.labels: list[str] = []
        self.n_channels = 0
        self.factor = 1  # frames per block after resampling
        self.mean = np.zeros(0)
        self.scale = np.ones(0)
        self.centers: np.ndarray | None = None
        self.radius: np.ndarray | None = None  # (n_symbols,) reach of each codebook centre
        self.models: dict[str, StateModel] = {}
        #: label -> per-frame log-likelihood below which a window is "not this action".
        self.thresholds: dict[str, float] = {}
        #: multiplies log-likelihoods before they meet object evidence (calibrated in fit).
        self.temperature = 1.0 / SPOT_WINDOW
        #: (k,) the trainer's rest posture, when the training recordings showed one (spotting).
        self.rest_posture: np.ndarray | None = None

    @classmethod
    def paper(cls, seed: int = 0) -> HMMClassifier:
        """The paper's configuration: 10 states, 8 symbols, discrete, ergodic, raw angles."""
        return cls(n_states=10, n_symbols=8, emission="discrete", topology="ergodic", features="raw", seed=seed,
                   covariance="diag", standardise="global", resample=0, paths=1)

    @property
    def auto(self) -> bool:
        """True while some setting is still to be chosen by `fit`."""
        return any(getattr(self, k) is None for k in SETTINGS)

    def config(self) -> dict[str, Any]:
        """The settings (None where still to be chosen), seed, restarts and EM iterations."""
        out = {k: getattr(self, k) for k in SETTINGS}
        out.update(seed=self.seed, n_restarts=self.n_restarts, n_iter=self.n_iter)
        return out

    def _em(self, n_restarts: int | None = None) -> EMSettings:
        assert self.n_states is not None and self.emission is not None and self.topology is not None
        return EMSettings(n_states=self.n_states, emission=self.emission, covariance=self.covariance or "diag",
                          topology=self.topology, n_symbols=self.n_symbols or 8,
                          n_restarts=n_restarts or self.n_restarts, n_iter=self.n_iter,
                          paths=self.paths or 1)

    # ---------------------------------------------------------------------------------------
    # Training

    def fit(
        self, sequences: Sequence[Any], labels: Sequence[str], *, calibrate: bool = True,
        progress: Callable[[str, int], None] | None = None,
    ) -> HMMClassifier:
        """Train one HMM per distinct label; sequences (T,k) arrays, labels strings.

        Settings left at None are first chosen by stratified cross-validation on these data
        (`self.selection` then holds the choice and its CV accuracy). With `calibrate`, a
        2-fold cross-fit sets `temperature`, the factor on window log-likelihoods that makes
        their softmax match held-out accuracy (window scoring only). `progress(stage, n)` is
        called as each stage of the selection starts, with its number of new candidates.
        """
        seqs = check_sequences(sequences)
        labels = [str(x) for x in labels]
        if len(labels) != len(seqs):
            raise InputError(f"mismatched lengths: {len(seqs)} sequences, {len(labels)} labels")
        if any(not lb for lb in labels):
            raise InputError("labels must be non-empty strings")
        with threadpool_limits(limits=1, user_api="blas"):  # tiny matrices: extra threads only spin
            return self._fit(seqs, labels, calibrate=calibrate, progress=progress)

    def _fit(self, seqs: list[np.ndarray], labels: list[str], *, calibrate: bool,
             progress: Callable[[str, int], None] | None) -> HMMClassifier:
        if not self.auto:
            return self._fit_fixed(seqs, labels, calibrate=calibrate)
        from domains.workers import default_workers, in_worker, worker_pool
        from learning.actions.select import select

        workers = default_workers() if self.workers is None else self.workers
        pool = worker_pool(workers, blas_threads=1, import_main=False) if workers > 1 and not in_worker() else None
        try:
            self.selection = select(seqs, labels, fixed=self.fixed, seed=self.seed, workers=workers,
                                    progress=progress, members=self.members, pool=pool)
            for k, v in self.selection.config.items():
                setattr(self, k, v)
            # Further members fit as the search's candidates did (one EM start): their average,
            # not each one's best start, is what the CV measured.
            members = [HMMClassifier(**t.config, seed=self.seed, n_restarts=CV_RESTARTS, n_iter=self.n_iter)
                       for t in self.selection.trials[1:self.selection.members]]
            # The further members fit in the pool while this process fits the best one.
            futures = [pool.submit(_fit_member, (m, seqs, labels)) for m in members] if pool is not None else []
            self._fit_fixed(seqs, labels, calibrate=calibrate, windows=not members)  # an average scores no windows
            self.ensemble = [f.result() for f in futures] if pool is not None else [
                _fit_member((m, seqs, labels)) for m in members]
        finally:
            if pool is not None:
                pool.shutdown(cancel_futures=True)
        return self

    def _fit_fixed(self, seqs: list[np.ndarray], labels: list[str], *, calibrate: bool,
                   windows: bool = True) -> HMMClassifier:
        """Fit with every setting fixed; `windows`: also the thresholds and temperature of window
        scoring (spotting), when the settings allow it."""
        assert self.features is not None and self.standardise is not None and self.resample is not None
        self.factor = downsample_factor([s.shape[0] for s in seqs], self.resample) if self.resample else 1
        feats = [prepare(s, self.features, self.standardise, self.factor) for s in seqs]
        frames = np.concatenate(feats)
        self.n_channels = seqs[0].shape[1]
        self.mean = frames.mean(axis=0)
        self.scale = np.where(frames.std(axis=0) > 1e-9, frames.std(axis=0), 1.0)
        z = [(f - self.mean) / self.scale for f in feats]
        self.centers = self.radius = None
        if self.emission == "discrete":
            self.centers = fit_codebook(np.concatenate(z), self.n_symbols or 8, self.seed)
            self.radius = codebook_radius(np.concatenate(z), self.centers)
        self.labels = sorted(set(labels))
        self.models = {}
        em = self._em()
        for li, label in enumerate(self.labels):
            mine = [x for x, y in zip(z, labels, strict=True) if y == label]
            self.models[label] = fit_model(mine, em, seed=self.seed * 1000 + li, centers=self.centers)
        self.thresholds = {}
        if windows and self.windows_supported:  # thresholds serve spotting, which scores windows
            self.thresholds = {label: self._threshold([x for x, y in zip(z, labels, strict=True) if y == label],
                                                      label) for label in self.labels}
        self.temperature = 1.0 / SPOT_WINDOW
        if windows and calibrate and len(self.labels) > 1 and self.windows_supported:
            self.temperature = self._calibrate(seqs, labels)
        return self

    def _threshold(self, mine: list[np.ndarray], label: str) -> float:
        per_frame = []
        for x in mine:
            w = min(SPOT_WINDOW, x.shape[0])
            per_frame.append(self._windows_z(x, label, w) / w)
        pf = np.concatenate(per_frame)
        pf = pf[np.isfinite(pf)]  # a window no state path can emit (underflow) says nothing of the tail
        if pf.size == 0:
            return -1e300
        low, mid = np.percentile(pf, [THRESHOLD_PERCENTILE, 50.0])
        # The low tail extended by its own spread: new people move a little differently.
        return float(low - (mid - low))

    def _calibrate(self, seqs: list[np.ndarray], labels: list[str]) -> float:
        """Temperature maximising the held-out log-probability of the true label per window."""
        folds: list[list[int]] = [[], []]
        for label in self.labels:
            idx = [i for i, y in enumerate(labels) if y == label]
            if len(idx) < 2:
                return 1.0 / SPOT_WINDOW  # too little data to hold any out
            for j, i in enumerate(idx):
                folds[j % 2].append(i)
        scores, truth = [], []
        for k in (0, 1):
            train, test = folds[k], folds[1 - k]
            cfg = {**self.config(), "n_restarts": 1}
            sub = HMMClassifier(**cfg).fit([seqs[i] for i in train], [labels[i] for i in train], calibrate=False)
            for i in test:
                if seqs[i].shape[0] < SPOT_WINDOW:
                    continue
                ll = sub.window_log_likelihoods(seqs[i])
                scores.append(ll)
                truth.append(np.full(ll.shape[0], sub.labels.index(labels[i])))
        if not scores:
            return 1.0 / SPOT_WINDOW
        # A window some model cannot emit (-inf) stays the least likely, finitely: -inf - -inf
        # would make every temperature's score NaN.
        ll_all, y = np.maximum(np.concatenate(scores), -1e300), np.concatenate(truth)
        grid = np.geomspace(1e-3, 1.0, 61)
        best, best_val = grid[0], -np.inf
        for beta in grid:
            s = beta * ll_all
            s = s - s.max(axis=1, keepdims=True)
            logp = s[np.arange(len(y)), y] - np.log(np.exp(s).sum(axis=1))
            if logp.mean() > best_val:
                best, best_val = beta, logp.mean()
        return float(best)

    # ---------------------------------------------------------------------------------------
    # Scoring

    @property
    def windows_supported(self) -> bool:
        """Sliding windows of a stream can be scored (one model, no per-sequence standardisation, no
        resampling)."""
        return self.standardise == "global" and self.factor == 1 and not self.ensemble

    def _require_fitted(self) -> None:
        if not self.models:
            raise InputError("the classifier is not trained; call fit() or load() first")

    def _prepare(self, seq: Any) -> np.ndarray:
        """Validate one (T,k) sequence and return its standardised features."""
        self._require_fitted()
        (a,) = check_sequences([seq], min_len=1)
        if a.shape[1] != self.n_channels:
            raise InputError(f"sequence has {a.shape[1]} channels; the model was trained on {self.n_channels}")
        assert self.features is not None and self.standardise is not None
        return (prepare(a, self.features, self.standardise, self.factor) - self.mean) / self.scale

    def _log_b(self, z: np.ndarray, m: StateModel, symbols: np.ndarray | None = None) -> np.ndarray:
        """Per-frame emission log-likelihoods (T,S)."""
        return log_emission(z, m, symbols, self.centers, self.radius)

    def _windows_z(self, z: np.ndarray, label: str, window: int, step: int = 1) -> np.ndarray:
        m = self.models[label]
        return window_logliks(self._log_b(z, m), m.startprob, m.transmat, window, step)

    def log_likelihood_matrix(self, sequences: Sequence[Any]) -> np.ndarray:
        """log P(seq | model of each label): (n_sequences, n_labels), labels in `self.labels` order."""
        if isinstance(sequences, np.ndarray) and sequences.ndim == 2:
            sequences = [sequences]
        with threadpool_limits(limits=1, user_api="blas"):  # tiny matrices: extra threads only spin
            ll = self._log_likelihood_matrix([self._prepare(s) for s in sequences])
            if not self.ensemble:
                return ll
            # A model average: each member's per-frame log-likelihood (frames it sees), centred
            # per sequence, averaged, and scaled back to the sequence's frames.
            frames = np.array([np.asarray(s).shape[0] for s in sequences], dtype=float)
            total = np.zeros_like(ll)
            for m in [self, *self.ensemble]:
                part = ll if m is self else m._log_likelihood_matrix([m._prepare(s) for s in sequences])
                seen = np.ceil(frames / m.factor)[:, None]
                part = np.maximum(part, -1e300) / seen
                total += part - part.max(axis=1, keepdims=True)
            return total / (1 + len(self.ensemble)) * frames[:, None]

    def _log_likelihood_matrix(self, z: list[np.ndarray]) -> np.ndarray:
        symbols = [quantize(x, self.centers, self.radius) for x in z] if self.centers is not None else None
        cols = []
        for lb in self.labels:
            m = self.models[lb]
            log_bs = split_emission(z, m, symbols, self.centers, self.radius)
            cols.append(sequence_logliks(log_bs, m.startprob, m.transmat))
        return np.stack(cols, axis=1) if cols else np.zeros((len(z), 0))

    def log_likelihoods(self, seq: Any) -> dict[str, float]:
        """log P(seq | model of each label), one float per label."""
        row = self.log_likelihood_matrix([seq])[0]
        return {label: float(v) for label, v in zip(self.labels, row, strict=True)}

    def window_log_likelihoods(self, seq: Any, window: int = SPOT_WINDOW, step: int = 1) -> np.ndarray:
        """log-likelihood of every sliding window under every model: (n_windows, n_labels)."""
        z = self._prepare(seq)
        if not self.windows_supported:
            raise InputError("this model standardises or resamples whole sequences or averages several models, "
                             "so it cannot score sliding windows; train one with standardise='global', "
                             "resample=0 and members=1 for spotting")
        if z.shape[0] < window:
            raise InputError(f"sequence of {z.shape[0]} frames is shorter than the window ({window})")
        symbols = quantize(z, self.centers, self.radius) if self.centers is not None else None
        cols = []
        for lb in self.labels:
            m = self.models[lb]
            cols.append(window_logliks(self._log_b(z, m, symbols), m.startprob, m.transmat, window, step))
        return np.stack(cols, axis=1)

    def predict(self, sequences: Sequence[Any]) -> list[str]:
        """The most likely label of each sequence."""
        ll = self.log_likelihood_matrix(sequences)
        return [self.labels[int(i)] for i in np.argmax(ll, axis=1)]

    # ---------------------------------------------------------------------------------------
    # Persistence: JSON + npz only (a model file must never be able to run code)

    def save(self, directory: str | os.PathLike[str]) -> Path:
        """Write `model.json` and `arrays.npz` into `directory` (created if needed)."""
        from learning.actions.modelfile import save_model

        self._require_fitted()
        return save_model(self, Path(directory))

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> HMMClassifier:
        """Read a folder written by `save` (format /2, or /1), checking every array."""
        from learning.actions.modelfile import load_model

        return load_model(Path(directory))
