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
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any

import numpy as np

from domains.errors import InputError
from learning.actions.cv import (
    FoldResult,
    Trial,
    held_out_scores,
    run_folds,
    stratified_folds,
    trial,
)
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
#: Racing: a stage of more than RACE_MIN new candidates runs each on the first half of the
#: folds (rounded down: 2 of 5, 1 of 3); the better RACE_KEEP of them (at least RACE_MIN) go on
#: to the other folds.
RACE_MIN = 4
RACE_KEEP = 0.5
#: Model averaging: how many of the best configurations may be averaged (chosen by CV).
MEMBERS = (1, 3, 5, 7)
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
    #: how many of the best trials (`trials[:members]`) the model averages, and that average's
    #: CV accuracy (the mean of their held-out scores)
    members: int = 1
    members_cv: float = float("nan")

    def to_json(self) -> dict[str, Any]:
        """A JSON-able dict (saved with the model)."""
        return {
            "config": self.config, "cv_accuracy": self.cv_accuracy, "folds": list(self.folds),
            "n_folds": self.n_folds, "fixed": list(self.fixed), "seconds": round(self.seconds, 2),
            "members": self.members, "members_cv": self.members_cv,
            "trials": [{"config": t.config, "accuracy": t.accuracy, "margin": t.margin,
                        "folds": list(t.folds), "stage": t.stage} for t in self.trials],
        }

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> Selection:
        """The inverse of `to_json` (KeyError/TypeError/ValueError on a malformed dict)."""
        trials = tuple(Trial(dict(t["config"]), float(t["accuracy"]), float(t["margin"]),
                             tuple(float(x) for x in t["folds"]), str(t["stage"])) for t in d["trials"])
        return cls(dict(d["config"]), float(d["cv_accuracy"]), tuple(float(x) for x in d["folds"]),
                   int(d["n_folds"]), tuple(str(x) for x in d["fixed"]), trials, float(d["seconds"]),
                   int(d.get("members", 1)), float(d.get("members_cv", d["cv_accuracy"])))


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


def _order(trials: list[Trial]) -> list[int]:
    """Indices, best first: accuracy, then margin, then the order tried (a stable sort)."""
    return sorted(range(len(trials)), key=lambda i: (-round(trials[i].accuracy, 9), -trials[i].margin))


def _ranked(trials: list[Trial]) -> list[Trial]:
    return [trials[i] for i in _order(trials)]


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


class _Search:
    """The candidates cross-validated so far: complete trials (with their held-out scores) and
    those raced out after the first folds."""

    def __init__(self, seqs: list[np.ndarray], labels: list[str], folds: list[np.ndarray], seed: int,
                 workers: int, progress: Callable[[str, int], None] | None) -> None:
        self.seqs, self.labels, self.folds, self.seed = seqs, labels, folds, seed
        self.workers, self.progress = workers, progress
        self.pool: Executor | None = None
        self.tried: list[Trial] = []
        self.scores: list[np.ndarray] = []  # held-out scores of each complete trial
        self.raced: list[Trial] = []

    def _folds(self, jobs: list[tuple[dict[str, Any], np.ndarray]]) -> list[FoldResult]:
        return run_folds(self.seqs, self.labels, jobs, seed=self.seed, pool=self.pool, workers=self.workers)

    def run(self, cands: list[dict[str, Any]], stage: str) -> list[Trial]:
        """Cross-validate the new ones of `cands` (racing them when there are many); all trials ranked."""
        new: list[dict[str, Any]] = []
        for c in cands:
            if all(c != t.config for t in self.tried + self.raced) and c not in new:
                new.append(c)
        if self.progress is not None:
            self.progress(stage, len(new))
        folds = self.folds
        n_first = len(folds) // 2
        racing = len(new) > RACE_MIN and n_first >= 1
        first = folds[:n_first] if racing else folds
        res = self._folds([(c, f) for c in new for f in first])
        per = [res[i * len(first):(i + 1) * len(first)] for i in range(len(new))]
        keep = list(range(len(new)))
        if racing:
            early = [trial(c, p, first, f"{stage}, raced out") for c, p in zip(new, per, strict=True)]
            keep = sorted(_order(early)[:max(RACE_MIN, int(np.ceil(RACE_KEEP * len(new))))])
            self.raced.extend(early[i] for i in range(len(new)) if i not in keep)
            rest = self._folds([(new[i], f) for i in keep for f in folds[n_first:]])
            n_rest = len(folds) - n_first
            for j, i in enumerate(keep):
                per[i] = list(per[i]) + rest[j * n_rest:(j + 1) * n_rest]
        for i in keep:
            self.tried.append(trial(new[i], per[i], folds, stage))
            self.scores.append(held_out_scores(per[i], folds, len(self.seqs)))
        return _ranked(self.tried)

    def average(self, members: int | None) -> tuple[int, float]:
        """How many of the best trials to average (`members`, else the MEMBERS count of best mean
        held-out accuracy, ties to the larger: averaging lowers the variance of the choice) and
        that average's CV accuracy. Averaging adds no fit: the held-out scores are kept."""
        order = _order(self.tried)
        names = sorted(set(self.labels))
        truth = np.array([names.index(lb) for lb in self.labels])
        best = (-1.0, 0)
        for m in (members,) if members is not None else MEMBERS:
            m = min(m, len(order))
            acc = float(np.mean(np.mean([self.scores[i] for i in order[:m]], axis=0).argmax(axis=1) == truth))
            best = max(best, (acc, m))
        return best[1], best[0]


def select(seqs: list[np.ndarray], labels: list[str], *, fixed: dict[str, Any], seed: int = 0,
           workers: int | None = None, progress: Callable[[str, int], None] | None = None,
           members: int | None = None, pool: Executor | None = None) -> Selection:
    """The settings (those not in `fixed`) with the best stratified CV accuracy on these data, and
    how many of the best to average (`members`, or chosen from MEMBERS by CV when None).

    `pool`: the caller's worker pool (left open); without one, a pool of `workers` is made."""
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
    search = _Search(seqs, labels, folds, seed, workers, progress)
    own = pool is None and workers > 1 and not in_worker()
    search.pool = worker_pool(workers, blas_threads=1, import_main=False) if own else pool
    run = search.run
    try:
        ranked = run(structure_candidates(shape, fixed), "structure")
        ranked = run(size_candidates(_best_of(ranked, "left-right") + _best_of(ranked, "ergodic"), shape, fixed),
                     "size")
        lr = _best_of(ranked, "left-right")
        ranked = run(paths_candidates(lr[0], fixed) if lr else [], "paths")
        ranked = run(emission_candidates(ranked[0].config, shape, fixed), "emission")
        ranked = run(refine_candidates(ranked[0].config, shape, fixed), "refine")
    finally:
        if own and search.pool is not None:
            search.pool.shutdown(cancel_futures=True)
    best = ranked[0]
    n_members, members_cv = search.average(members)
    return Selection(best.config, best.accuracy, best.folds, k, tuple(sorted(fixed)),
                     tuple(ranked) + tuple(search.raced), round(time.perf_counter() - t0, 2), n_members, members_cv)
