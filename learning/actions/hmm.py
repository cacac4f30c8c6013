"""One HMM per label over multichannel sequences (paper 3.3.1), trained with hmmlearn's EM.

Works on any signal: sequences are (T,k) arrays with any k and length. Frames are standardised
with the training statistics; `discrete` emissions quantise them with K-means into `n_symbols`
symbols, `gaussian` ones use diagonal Gaussians. Every model is initialised so that each state
owns part of the data (ergodic: K-means clusters of the frames; left-right: equal time slices
of each sequence), EM is restarted from perturbed copies of that start and the best fit kept.
Emission probabilities are floored so an unseen symbol costs a finite penalty, never -inf.
"""

from __future__ import annotations

import json
import logging
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from sklearn.cluster import KMeans

from domains.errors import InputError
from domains.files import write_atomic
from learning.actions.forward import sequence_loglik, window_logliks
from learning.actions.quantize import FEATURES, codebook_radius, features, fit_codebook, quantize

FORMAT = "pad.hmm-classifier/1"
EMISSIONS = ("discrete", "gaussian")
TOPOLOGIES = ("ergodic", "left-right")
#: Floor on every emission probability (discrete) before renormalising.
EMISSION_FLOOR = 1e-3
#: Spotting window of the paper (frames) used to learn the "no action" thresholds.
SPOT_WINDOW = 15
#: A window does not look like an action when its per-frame log-likelihood is below this
#: percentile of the model's own training windows minus (median - that percentile).
THRESHOLD_PERCENTILE = 0.1


class ModelFileError(InputError):
    """A saved model folder is missing, malformed or inconsistent."""


@dataclass
class _Model:
    """One label's HMM: start (S,), transitions (S,S), emission parameters."""

    startprob: np.ndarray
    transmat: np.ndarray
    emission: np.ndarray | None = None  # (S, n_symbols) discrete
    means: np.ndarray | None = None  # (S, d) gaussian
    variances: np.ndarray | None = None  # (S, d) gaussian, diagonal


def _check_sequences(sequences: Sequence[Any], *, min_len: int = 2) -> list[np.ndarray]:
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


class HMMClassifier:
    """One HMM per label; classify a sequence by the label whose model explains it best."""

    def __init__(
        self,
        n_states: int = 6,
        n_symbols: int = 8,
        emission: str = "gaussian",
        topology: str = "left-right",
        features: str = "raw",
        seed: int = 0,
        *,
        n_restarts: int = 3,
        n_iter: int = 30,
    ) -> None:
        if emission not in EMISSIONS:
            raise InputError(f"unknown emission '{emission}'; known: {', '.join(EMISSIONS)}")
        if topology not in TOPOLOGIES:
            raise InputError(f"unknown topology '{topology}'; known: {', '.join(TOPOLOGIES)}")
        if features not in FEATURES:
            raise InputError(f"unknown features '{features}'; known: {', '.join(FEATURES)}")
        if int(n_states) < 1 or int(n_symbols) < 2 or int(n_restarts) < 1 or int(n_iter) < 1:
            raise InputError(
                f"need n_states >= 1, n_symbols >= 2, n_restarts >= 1, n_iter >= 1; got "
                f"{n_states}, {n_symbols}, {n_restarts}, {n_iter}"
            )
        self.n_states = int(n_states)
        self.n_symbols = int(n_symbols)
        self.emission = emission
        self.topology = topology
        self.features = features
        self.seed = int(seed)
        self.n_restarts = int(n_restarts)
        self.n_iter = int(n_iter)
        self.labels: list[str] = []
        self.n_channels = 0
        self.mean = np.zeros(0)
        self.scale = np.ones(0)
        self.centers: np.ndarray | None = None
        self.radius: np.ndarray | None = None  # (n_symbols,) reach of each codebook centre
        self.models: dict[str, _Model] = {}
        #: label -> per-frame log-likelihood below which a window is "not this action".
        self.thresholds: dict[str, float] = {}
        #: multiplies log-likelihoods before they meet object evidence (calibrated in fit).
        self.temperature = 1.0 / SPOT_WINDOW

    @classmethod
    def paper(cls, seed: int = 0) -> HMMClassifier:
        """The paper's configuration: 10 states, 8 symbols, discrete, ergodic, raw angles."""
        return cls(
            n_states=10, n_symbols=8, emission="discrete", topology="ergodic", features="raw", seed=seed
        )

    def config(self) -> dict[str, Any]:
        """The constructor arguments."""
        return {
            "n_states": self.n_states,
            "n_symbols": self.n_symbols,
            "emission": self.emission,
            "topology": self.topology,
            "features": self.features,
            "seed": self.seed,
            "n_restarts": self.n_restarts,
            "n_iter": self.n_iter,
        }

    # ---------------------------------------------------------------------------------------
    # Training

    def fit(
        self, sequences: Sequence[Any], labels: Sequence[str], *, calibrate: bool = True
    ) -> HMMClassifier:
        """Train one HMM per distinct label; sequences (T,k) arrays, labels strings.

        With `calibrate`, a 2-fold cross-fit on the training data sets `temperature`, the
        factor on window log-likelihoods that makes their softmax match held-out accuracy.
        """
        seqs = _check_sequences(sequences)
        labels = [str(x) for x in labels]
        if len(labels) != len(seqs):
            raise InputError(f"mismatched lengths: {len(seqs)} sequences, {len(labels)} labels")
        if any(not lb for lb in labels):
            raise InputError("labels must be non-empty strings")
        feats = [features(s, self.features) for s in seqs]
        frames = np.concatenate(feats)
        self.n_channels = seqs[0].shape[1]
        self.mean = frames.mean(axis=0)
        self.scale = np.where(frames.std(axis=0) > 1e-9, frames.std(axis=0), 1.0)
        z = [(f - self.mean) / self.scale for f in feats]
        if self.emission == "discrete":
            self.centers = fit_codebook(np.concatenate(z), self.n_symbols, self.seed)
            self.radius = codebook_radius(np.concatenate(z), self.centers)
        self.labels = sorted(set(labels))
        self.models = {}
        for li, label in enumerate(self.labels):
            mine = [x for x, y in zip(z, labels, strict=True) if y == label]
            self.models[label] = self._fit_one(mine, seed=self.seed * 1000 + li)
        self.thresholds = {}
        for label in self.labels:
            mine = [x for x, y in zip(z, labels, strict=True) if y == label]
            per_frame = []
            for x in mine:
                w = min(SPOT_WINDOW, x.shape[0])
                per_frame.append(self._windows_z(x, label, w) / w)
            pf = np.concatenate(per_frame)
            low, mid = np.percentile(pf, [THRESHOLD_PERCENTILE, 50.0])
            # The low tail extended by its own spread: new people move a little differently.
            self.thresholds[label] = float(low - (mid - low))
        self.temperature = 1.0 / SPOT_WINDOW
        if calibrate and len(self.labels) > 1:
            self.temperature = self._calibrate(seqs, labels)
        return self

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
            sub = HMMClassifier(**cfg).fit(
                [seqs[i] for i in train], [labels[i] for i in train], calibrate=False
            )
            for i in test:
                if seqs[i].shape[0] < SPOT_WINDOW:
                    continue
                ll = sub.window_log_likelihoods(seqs[i])
                scores.append(ll)
                truth.append(np.full(ll.shape[0], sub.labels.index(labels[i])))
        if not scores:
            return 1.0 / SPOT_WINDOW
        ll_all, y = np.concatenate(scores), np.concatenate(truth)
        grid = np.geomspace(1e-3, 1.0, 61)
        best, best_val = grid[0], -np.inf
        for beta in grid:
            s = beta * ll_all
            s = s - s.max(axis=1, keepdims=True)
            logp = s[np.arange(len(y)), y] - np.log(np.exp(s).sum(axis=1))
            if logp.mean() > best_val:
                best, best_val = beta, logp.mean()
        return float(best)

    def _fit_one(self, z: list[np.ndarray], seed: int) -> _Model:
        """EM from a data-driven start, restarted from perturbed copies; best log-likelihood kept."""
        from hmmlearn import hmm

        logging.getLogger("hmmlearn").setLevel(logging.ERROR)  # convergence chatter
        n_states = max(1, min(self.n_states, min(x.shape[0] for x in z)))
        x_all = np.concatenate(z)
        lengths = [x.shape[0] for x in z]
        sym = [quantize(x, self.centers) for x in z] if self.centers is not None else None
        best: tuple[float, _Model] | None = None
        for r in range(self.n_restarts):
            rng = np.random.default_rng([seed, r])
            start, trans, assign = self._initial(z, n_states, rng, perturb=r > 0)
            if self.emission == "discrete":
                assert sym is not None
                s_all = np.concatenate(sym)
                emis = np.full((n_states, self.n_symbols), 0.5)
                np.add.at(emis, (assign, s_all), 1.0)
                emis /= emis.sum(axis=1, keepdims=True)
                model: Any = hmm.CategoricalHMM(
                    n_components=n_states,
                    n_features=self.n_symbols,
                    emissionprob_prior=1.1,
                    n_iter=self.n_iter,
                    random_state=int(rng.integers(2**31)),
                    init_params="",
                    params="ste",
                    implementation="scaling",
                )
                model.emissionprob_ = emis
                data = s_all[:, None]
            else:
                means = np.stack(
                    [x_all[assign == s].mean(axis=0) if np.any(assign == s) else x_all.mean(axis=0)
                     for s in range(n_states)]
                )
                var = np.stack(
                    [x_all[assign == s].var(axis=0) if np.sum(assign == s) > 1 else x_all.var(axis=0)
                     for s in range(n_states)]
                )
                model = hmm.GaussianHMM(
                    n_components=n_states,
                    covariance_type="diag",
                    min_covar=1e-2,
                    n_iter=self.n_iter,
                    random_state=int(rng.integers(2**31)),
                    init_params="",
                    params="stmc",
                    implementation="scaling",
                )
                model.means_ = means
                model.covars_ = np.maximum(var, 1e-2)
                data = x_all
            model.startprob_ = start
            model.transmat_ = trans
            try:
                model.fit(data, lengths)
            except ValueError:  # a degenerate restart (e.g. a state lost all mass): skip it
                continue
            cand = self._from_hmmlearn(model)
            score = sum(self._score_z(x, cand, symbols=s) for x, s in
                        zip(z, sym if sym is not None else [None] * len(z), strict=True))
            if np.isfinite(score) and (best is None or score > best[0]):
                best = (score, cand)
        if best is None:
            raise InputError("EM failed on every restart; the training data may be degenerate")
        return best[1]

    def _initial(
        self, z: list[np.ndarray], n_states: int, rng: np.random.Generator, *, perturb: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Start, transitions and a state per frame such that every state owns some frames."""
        if self.topology == "left-right":
            # Bakis: stay, next, or skip one; each sequence cut in n_states equal time slices.
            trans = np.zeros((n_states, n_states))
            for i in range(n_states):
                nxt = [j for j in (i, i + 1, i + 2) if j < n_states]
                trans[i, nxt] = [0.6, 0.3, 0.1][: len(nxt)]
            trans /= trans.sum(axis=1, keepdims=True)
            start = np.zeros(n_states)
            start[0] = 1.0
            assign = np.concatenate(
                [np.minimum((np.arange(x.shape[0]) * n_states) // x.shape[0], n_states - 1) for x in z]
            )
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
            if self.topology == "ergodic":
                assign = np.where(flip, rng.integers(0, n_states, size=assign.shape[0]), assign)
        return start, trans, assign

    def _from_hmmlearn(self, model: Any) -> _Model:
        start = np.asarray(model.startprob_, dtype=float)
        trans = np.asarray(model.transmat_, dtype=float)
        # A state EM never left stays well-defined: rows of zeros become self-loops.
        bad = ~np.isfinite(trans).all(axis=1) | (trans.sum(axis=1) <= 0)
        trans[bad] = 0.0
        trans[bad, np.flatnonzero(bad)] = 1.0
        trans /= trans.sum(axis=1, keepdims=True)
        if self.emission == "discrete":
            e = np.nan_to_num(np.asarray(model.emissionprob_, dtype=float), nan=0.0)
            e = (e + EMISSION_FLOOR) / (e + EMISSION_FLOOR).sum(axis=1, keepdims=True)
            return _Model(start, trans, emission=e)
        return _Model(
            start,
            trans,
            means=np.asarray(model.means_, dtype=float),
            variances=np.asarray(
                np.diagonal(model.covars_, axis1=1, axis2=2) if model.covars_.ndim == 3 else model.covars_,
                dtype=float,
            ),
        )

    # ---------------------------------------------------------------------------------------
    # Scoring

    def _require_fitted(self) -> None:
        if not self.models:
            raise InputError("the classifier is not trained; call fit() or load() first")

    def _prepare(self, seq: Any) -> np.ndarray:
        """Validate one (T,k) sequence and return its standardised features."""
        self._require_fitted()
        (a,) = _check_sequences([seq], min_len=1)
        if a.shape[1] != self.n_channels:
            raise InputError(f"sequence has {a.shape[1]} channels; the model was trained on {self.n_channels}")
        return (features(a, self.features) - self.mean) / self.scale

    def _log_b(self, z: np.ndarray, m: _Model, symbols: np.ndarray | None = None) -> np.ndarray:
        """Per-frame emission log-likelihoods (T,S)."""
        if m.emission is not None:
            assert self.centers is not None
            s = quantize(z, self.centers, self.radius) if symbols is None else symbols
            # A frame unlike every training frame (-1) costs less than any seen symbol, finitely.
            return np.where(s[:, None] >= 0, np.log(m.emission[:, s].T), np.log(EMISSION_FLOOR / 2))
        assert m.means is not None and m.variances is not None
        var = m.variances
        d = z[:, None, :] - m.means[None, :, :]
        return -0.5 * ((d**2 / var[None]).sum(axis=2) + np.log(2 * np.pi * var).sum(axis=1)[None])

    def _score_z(self, z: np.ndarray, m: _Model, symbols: np.ndarray | None = None) -> float:
        return sequence_loglik(self._log_b(z, m, symbols), m.startprob, m.transmat)

    def _windows_z(self, z: np.ndarray, label: str, window: int, step: int = 1) -> np.ndarray:
        m = self.models[label]
        return window_logliks(self._log_b(z, m), m.startprob, m.transmat, window, step)

    def log_likelihoods(self, seq: Any) -> dict[str, float]:
        """log P(seq | model of each label), one float per label."""
        z = self._prepare(seq)
        return {label: self._score_z(z, self.models[label]) for label in self.labels}

    def window_log_likelihoods(self, seq: Any, window: int = SPOT_WINDOW, step: int = 1) -> np.ndarray:
        """log-likelihood of every sliding window under every model: (n_windows, n_labels)."""
        z = self._prepare(seq)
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
        if isinstance(sequences, np.ndarray) and sequences.ndim == 2:
            sequences = [sequences]
        out = []
        for s in sequences:
            ll = self.log_likelihoods(s)
            out.append(max(self.labels, key=lambda k: ll[k]))
        return out

    # ---------------------------------------------------------------------------------------
    # Persistence: JSON + npz only (a model file must never be able to run code)

    def save(self, directory: str | os.PathLike[str]) -> Path:
        """Write `model.json` and `arrays.npz` into `directory` (created if needed)."""
        import io

        self._require_fitted()
        d = Path(directory)
        arrays: dict[str, np.ndarray] = {"mean": self.mean, "scale": self.scale}
        if self.centers is not None and self.radius is not None:
            arrays["centers"] = self.centers
            arrays["radius"] = self.radius
        for i, label in enumerate(self.labels):
            m = self.models[label]
            arrays[f"m{i}_startprob"] = m.startprob
            arrays[f"m{i}_transmat"] = m.transmat
            if m.emission is not None:
                arrays[f"m{i}_emission"] = m.emission
            else:
                assert m.means is not None and m.variances is not None
                arrays[f"m{i}_means"] = m.means
                arrays[f"m{i}_variances"] = m.variances
        buf = io.BytesIO()
        np.savez(buf, **arrays)  # type: ignore[arg-type]
        write_atomic(d / "arrays.npz", buf.getvalue())
        meta = {
            "format": FORMAT,
            "config": self.config(),
            "labels": self.labels,
            "n_channels": self.n_channels,
            "thresholds": self.thresholds,
            "temperature": self.temperature,
        }
        write_atomic(d / "model.json", json.dumps(meta, indent=2) + "\n")
        return d

    @classmethod
    def load(cls, directory: str | os.PathLike[str]) -> HMMClassifier:
        """Read a folder written by `save`, checking every array's shape and value."""
        d = Path(directory)
        try:
            meta = json.loads((d / "model.json").read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ModelFileError(f"{d}: no model.json (not a saved HMMClassifier)") from None
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise ModelFileError(f"{d / 'model.json'}: not valid JSON ({err})") from None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            got = meta.get("format") if isinstance(meta, dict) else None
            raise ModelFileError(f"{d / 'model.json'}: format {got!r}, expected {FORMAT!r}")
        try:
            clf = cls(**meta["config"])
            labels = [str(x) for x in meta["labels"]]
            n_channels = int(meta["n_channels"])
            thresholds = {str(k): float(v) for k, v in meta["thresholds"].items()}
            temperature = float(meta["temperature"])
        except (KeyError, TypeError, ValueError) as err:
            raise ModelFileError(f"{d / 'model.json'}: malformed ({err})") from None
        if not labels or set(thresholds) != set(labels):
            raise ModelFileError(f"{d / 'model.json'}: labels and thresholds disagree")
        try:
            with np.load(d / "arrays.npz", allow_pickle=False) as npz:
                arrays = {k: np.asarray(npz[k]) for k in npz.files}
        except FileNotFoundError:
            raise ModelFileError(f"{d}: no arrays.npz") from None
        except (OSError, ValueError, EOFError) as err:
            raise ModelFileError(f"{d / 'arrays.npz'}: not a readable npz without objects ({err})") from None

        def get(key: str, shape: tuple[int | None, ...]) -> np.ndarray:
            if key not in arrays:
                raise ModelFileError(f"{d / 'arrays.npz'}: missing array '{key}'")
            a = arrays[key]
            if a.dtype.kind not in "fiu" or a.ndim != len(shape) or any(
                s is not None and s != n for s, n in zip(shape, a.shape, strict=True)
            ):
                raise ModelFileError(f"{d / 'arrays.npz'}: '{key}' has shape {a.shape}, expected {shape}")
            a = a.astype(float)
            if not np.all(np.isfinite(a)):
                raise ModelFileError(f"{d / 'arrays.npz'}: '{key}' contains NaN or infinite values")
            return a

        def stochastic(key: str, a: np.ndarray) -> np.ndarray:
            if np.any(a < 0) or not np.allclose(a.sum(axis=-1), 1.0, atol=1e-6):
                raise ModelFileError(f"{d / 'arrays.npz'}: '{key}' is not a probability table")
            return a

        dim = n_channels
        if not np.isfinite(temperature) or temperature <= 0:
            raise ModelFileError(f"{d / 'model.json'}: temperature must be positive, got {temperature}")
        clf.labels, clf.n_channels, clf.thresholds = labels, n_channels, thresholds
        clf.temperature = temperature
        clf.mean = get("mean", (dim,))
        clf.scale = get("scale", (dim,))
        if np.any(clf.scale <= 0):
            raise ModelFileError(f"{d / 'arrays.npz'}: 'scale' must be positive")
        if clf.emission == "discrete":
            clf.centers = get("centers", (clf.n_symbols, dim))
            clf.radius = get("radius", (clf.n_symbols,))
        for i, label in enumerate(labels):
            start = stochastic(f"m{i}_startprob", get(f"m{i}_startprob", (None,)))
            s = start.shape[0]
            trans = stochastic(f"m{i}_transmat", get(f"m{i}_transmat", (s, s)))
            if clf.emission == "discrete":
                emis = stochastic(f"m{i}_emission", get(f"m{i}_emission", (s, clf.n_symbols)))
                if np.any(emis <= 0):
                    raise ModelFileError(f"{d / 'arrays.npz'}: 'm{i}_emission' has zero probabilities")
                clf.models[label] = _Model(start, trans, emission=emis)
            else:
                var = get(f"m{i}_variances", (s, dim))
                if np.any(var <= 0):
                    raise ModelFileError(f"{d / 'arrays.npz'}: 'm{i}_variances' must be positive")
                clf.models[label] = _Model(start, trans, means=get(f"m{i}_means", (s, dim)), variances=var)
        return clf
