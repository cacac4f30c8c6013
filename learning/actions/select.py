"""Choosing an HMMClassifier's settings by stratified cross-validation on the training data.

A greedy, staged search: each stage varies one group of settings around the best candidates
so far, and every candidate is cross-validated on the same stratified folds (`cv.evaluate`,
parallel over candidates and folds in the project's worker pool):

1. structure: topology (left-right, ergodic) x features (raw, both, velocity) x
   standardisation (global, per sequence: skipped when the data are standardised per
   sequence already) x resampling (off, and RESAMPLE_TARGET frames when sequences are LONG),
   with diagonal Gaussians and a middling number of states;
2. size: the state ladder of the best left-right and the best ergodic structure;
3. paths: 2 and 3 parallel left-right chains (a label performed in distinct ways);
4. emission: full and tied covariances, discrete codebooks of 8, 16, 32 symbols;
5. refine: the ladder's neighbours of the best number of states.

A candidate's score is its mean held-out accuracy; ties go to the higher mean held-out margin
(per-frame log-likelihood of the true label's model over the best other's), then to the
candidate tried first. A setting given by the caller is never varied. The work depends on the
data only, never on a clock, so a seed gives the same choice on every machine; its cost is
bounded by the candidate count (about 25-35) times the folds.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from domains.errors import InputError
from learning.actions.cv import Trial, evaluate, stratified_folds
from learning.actions.features import downsample_factor
from learning.actions.hmm import SETTINGS, canonical

#: Folds of the cross-validation: 5, or 3 from LARGE training sequences on (fewer when a label
#: has fewer sequences than that).
FOLDS = 5
LARGE_FOLDS = 3
LARGE = 150
#: Sequences whose median length exceeds LONG frames are also tried resampled to RESAMPLE_TARGET;
#: beyond VERY_LONG frames only resampled (48 states cannot use more frames than that anyway).
LONG = 120
VERY_LONG = 960
RESAMPLE_TARGET = 60
#: The search runs on at most this many training sequences (a stratified, seeded subsample):
#: its cost grows with the data, its choice hardly does. The final fit uses every sequence.
SEARCH_SEQUENCES = 300
#: Numbers of states tried (left-right: those up to the median length; ergodic: all).
LR_LADDER = (3, 5, 8, 12, 16, 24, 32, 48)
ERGODIC_LADDER = (3, 5, 8, 12)
#: The settings the search varies: every one of the classifier's.
SETTINGS_TRIED = SETTINGS
#: Settings used where cross-validation cannot run (a label with a single sequence), and the
#: base every candidate varies.
FALLBACK: dict[str, Any] = {"topology": "left-right", "paths": 1, "n_states": 6, "emission": "gaussian",
                            "covariance": "diag", "n_symbols": 8, "features": "raw",
                            "standardise": "global", "resample": 0}


@dataclass(frozen=True)
class Selection:
    """The settings chosen, their CV accuracy, and every candidate tried (best first)."""

    config: dict[str, Any]
    cv_accuracy: float
    folds: tuple[float, ...]
    n_folds: int
    fixed: tuple[str, ...]
    trials: tuple[Trial, ...]
    seconds: float

    def to_json(self) -> dict[str, Any]:
        """A JSON-able dict (saved with the model)."""
        return {
            "config": self.config, "cv_accuracy": self.cv_accuracy, "folds": list(self.folds),
            "n_folds": self.n_folds, "fixed": list(self.fixed), "seconds": round(self.seconds, 2),
            "trials": [{"config": t.config, "accuracy": t.accuracy, "margin": t.margin,
                        "folds": list(t.folds), "stage": t.stage} for t in self.trials],
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Selection:
        """The inverse of `to_json` (KeyError/TypeError/ValueError on a malformed dict)."""
        trials = tuple(Trial(dict(t["config"]), float(t["accuracy"]), float(t["margin"]),
                             tuple(float(x) for x in t["folds"]), str(t["stage"])) for t in d["trials"])
        return cls(dict(d["config"]), float(d["cv_accuracy"]), tuple(float(x) for x in d["folds"]),
                   int(d["n_folds"]), tuple(str(x) for x in d["fixed"]), trials, float(d["seconds"]))


@dataclass(frozen=True)
class DataShape:
    """What the candidates depend on: lengths, channels, whether sequences are standardised."""

    lengths: tuple[int, ...]
    channels: int
    standardised: bool  # every sequence already has one per-channel mean and spread

    def frames(self, resample: int) -> float:
        """Median length in frames after resampling."""
        factor = downsample_factor(list(self.lengths), resample) if resample else 1
        return float(np.median(self.lengths)) / factor


def describe(seqs: list[np.ndarray]) -> DataShape:
    """The DataShape of training sequences."""
    means = np.stack([s.mean(axis=0) for s in seqs])
    stds = np.stack([s.std(axis=0) for s in seqs])
    spread = max(float(stds.max()), 1e-12)
    # Per-sequence standardisation is then one affine map for all, which the global one absorbs.
    standardised = bool(np.all(np.abs(means - means[0]) <= 1e-3 * spread)
                        and np.all(np.abs(stds - stds[0]) <= 1e-2 * spread))
    return DataShape(tuple(s.shape[0] for s in seqs), seqs[0].shape[1], standardised)


# ------------------------------------------------------------------------------- candidates


def _cand(base: dict[str, Any], fixed: dict[str, Any], **change: Any) -> dict[str, Any]:
    """`base` with `change` applied, the caller's fixed settings always winning, settings that
    do not apply at their neutral values (so equal models are one candidate)."""
    return canonical({**base, **change, **fixed})


def _ladder(shape: DataShape, cfg: dict[str, Any]) -> list[int]:
    if cfg["topology"] == "ergodic":
        return list(ERGODIC_LADDER)
    top = max(3.0, shape.frames(cfg["resample"]))
    return [s for s in LR_LADDER if s <= top] or [3]


def structure_candidates(shape: DataShape, fixed: dict[str, Any]) -> list[dict[str, Any]]:
    """Stage 1: topology x features x standardisation (x resampling)."""
    median = float(np.median(shape.lengths))
    resamples = (RESAMPLE_TARGET,) if median > VERY_LONG else (0, RESAMPLE_TARGET) if median > LONG else (0,)
    standards = ("global",) if shape.standardised else ("global", "sequence")
    out = []
    for resample in resamples:
        for topology in ("left-right", "ergodic"):
            for feats in ("raw", "both", "velocity"):
                for std in standards:
                    c = _cand(FALLBACK, fixed, topology=topology, features=feats, standardise=std,
                              resample=resample)
                    if "n_states" not in fixed:
                        frames = shape.frames(c["resample"])
                        c["n_states"] = 5 if c["topology"] == "ergodic" else int(np.clip(round(frames / 3), 3, 24))
                    out.append(c)
    return out


def size_candidates(best: list[dict[str, Any]], shape: DataShape, fixed: dict[str, Any]) -> list[dict[str, Any]]:
    """Stage 2: the state ladder of each of `best`."""
    if "n_states" in fixed:
        return []
    return [_cand(b, fixed, n_states=s) for b in best for s in _ladder(shape, b)]


def paths_candidates(best: dict[str, Any], fixed: dict[str, Any]) -> list[dict[str, Any]]:
    """Stage 3: parallel left-right chains."""
    if best["topology"] != "left-right" or "paths" in fixed:
        return []
    return [_cand(best, fixed, paths=p) for p in (2, 3)]


def emission_candidates(best: dict[str, Any], shape: DataShape, fixed: dict[str, Any]) -> list[dict[str, Any]]:
    """Stage 4: full and tied covariances (more than one dimension), discrete codebooks."""
    dims = shape.channels * (2 if best["features"] == "both" else 1)
    out = [_cand(best, fixed, emission="gaussian", covariance=c) for c in ("full", "tied") if dims > 1]
    return out + [_cand(best, fixed, emission="discrete", n_symbols=k) for k in (8, 16, 32)]


def refine_candidates(best: dict[str, Any], shape: DataShape, fixed: dict[str, Any]) -> list[dict[str, Any]]:
    """Stage 5: the ladder's neighbours of the best number of states."""
    if "n_states" in fixed:
        return []
    ladder = _ladder(shape, best)
    i = int(np.argmin([abs(s - best["n_states"]) for s in ladder]))
    return [_cand(best, fixed, n_states=ladder[j]) for j in (i - 1, i + 1) if 0 <= j < len(ladder)]


# ------------------------------------------------------------------------------- search


def _ranked(trials: list[Trial]) -> list[Trial]:
    """Best first: accuracy, then margin, then the order tried (a stable sort)."""
    return sorted(trials, key=lambda t: (-round(t.accuracy, 9), -t.margin))


def _best_of(ranked: list[Trial], topology: str) -> list[dict[str, Any]]:
    return [t.config for t in ranked if t.config["topology"] == topology][:1]


def n_folds(labels: list[str]) -> int:
    """Folds for these labels (0: some label has a single sequence, no CV possible)."""
    fewest = min(labels.count(lb) for lb in set(labels))
    k = min(FOLDS if len(labels) < LARGE else LARGE_FOLDS, fewest)
    return k if k >= 2 else 0


def subsample(labels: list[str], n: int, seed: int) -> list[int]:
    """About `n` indices, every label keeping its share (and at least FOLDS sequences), seeded."""
    rng = np.random.default_rng([seed, 1])
    out: list[int] = []
    for label in sorted(set(labels)):
        idx = np.flatnonzero(np.asarray(labels) == label)
        take = min(idx.size, max(FOLDS, int(round(n * idx.size / len(labels)))))
        out.extend(int(i) for i in rng.choice(idx, size=take, replace=False))
    return sorted(out)


def select(seqs: list[np.ndarray], labels: list[str], *, fixed: dict[str, Any], seed: int = 0,
           workers: int | None = None, progress: Callable[[str, int], None] | None = None) -> Selection:
    """The settings (those not in `fixed`) with the best stratified CV accuracy on these data."""
    from domains.workers import default_workers, in_worker, worker_pool

    t0 = time.perf_counter()
    if len(set(labels)) < 2:
        raise InputError(f"need sequences of at least two labels, got {sorted(set(labels))}")
    k = n_folds(labels)
    if k == 0:
        return Selection(_cand(FALLBACK, fixed), float("nan"), (), 0, tuple(sorted(fixed)), (),
                         round(time.perf_counter() - t0, 2))
    workers = default_workers() if workers is None else workers
    if len(seqs) > SEARCH_SEQUENCES:
        keep = subsample(labels, SEARCH_SEQUENCES, seed)
        seqs, labels = [seqs[i] for i in keep], [labels[i] for i in keep]
        k = n_folds(labels)
    folds = stratified_folds(labels, k, seed)
    shape = describe(seqs)
    tried: list[Trial] = []
    pool = worker_pool(workers, blas_threads=1, import_main=False) if workers > 1 and not in_worker() else None

    def run(cands: list[dict[str, Any]], stage: str) -> list[Trial]:
        new: list[dict[str, Any]] = []
        for c in cands:
            if all(c != t.config for t in tried) and c not in new:
                new.append(c)
        if progress is not None:
            progress(stage, len(new))
        if new:
            tried.extend(evaluate(seqs, labels, new, folds, seed=seed, stage=stage, pool=pool, workers=workers))
        return _ranked(tried)

    try:
        ranked = run(structure_candidates(shape, fixed), "structure")
        ranked = run(size_candidates(_best_of(ranked, "left-right") + _best_of(ranked, "ergodic"), shape, fixed),
                     "size")
        lr = _best_of(ranked, "left-right")
        ranked = run(paths_candidates(lr[0], fixed) if lr else [], "paths")
        ranked = run(emission_candidates(ranked[0].config, shape, fixed), "emission")
        ranked = run(refine_candidates(ranked[0].config, shape, fixed), "refine")
    finally:
        if pool is not None:
            pool.shutdown(cancel_futures=True)
    best = ranked[0]
    return Selection(best.config, best.accuracy, best.folds, k, tuple(sorted(fixed)), tuple(ranked),
                     round(time.perf_counter() - t0, 2))
