"""Choosing an HMMClassifier's settings by stratified cross-validation on the training data.

The search is staged, each stage starting from the best settings of the one before, and every
stage's candidates are cross-validated on the same stratified folds (in parallel over
candidates and folds, in the project's worker pool):

1. structure: features (raw, velocity, both) x standardisation (global, per sequence) x
   topology (left-right, ergodic), plus resampling when sequences are long, with diagonal
   Gaussians and a middling number of states;
2. size: the number of states of the best two structures, on a ladder scaled to the length
   of the sequences;
3. emission: full covariances and discrete codebooks of 8/16/32 symbols on the best size.

A candidate's score is its mean held-out accuracy; ties go to the higher mean held-out margin
(per-frame log-likelihood of the true label's model over the best other's), then to the
candidate tried first (the simpler). A setting given by the caller is never varied. The
amount of work depends on the data only (never on a clock), so a seed gives the same choice
on every machine.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from domains.errors import InputError
from learning.actions.features import downsample_factor

#: Folds of the cross-validation (fewer when a label has fewer training sequences).
FOLDS = 5
#: Sequences whose median length exceeds this are also tried resampled to RESAMPLE_TARGET.
LONG = 120
RESAMPLE_TARGET = 60
#: EM restarts and iterations of a candidate's fold fits (the final fit uses the classifier's).
CV_RESTARTS = 1
CV_ITER = 20
#: Settings used where cross-validation cannot run (a label with a single sequence).
FALLBACK: dict[str, Any] = {"topology": "left-right", "n_states": 6, "emission": "gaussian",
                            "covariance": "diag", "n_symbols": 8, "features": "raw",
                            "standardise": "global", "resample": 0}


@dataclass(frozen=True)
class Trial:
    """One candidate's cross-validated result."""

    config: dict[str, Any]
    accuracy: float
    margin: float
    folds: tuple[float, ...]
    stage: str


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


def stratified_folds(labels: Sequence[str], k: int, seed: int) -> list[np.ndarray]:
    """k disjoint index sets, each label spread evenly over them (shuffled by `seed`)."""
    rng = np.random.default_rng(seed)
    folds: list[list[int]] = [[] for _ in range(k)]
    offset = 0
    for label in sorted(set(labels)):
        idx = np.flatnonzero(np.asarray(labels) == label)
        rng.shuffle(idx)
        for j, i in enumerate(idx):
            folds[(j + offset) % k].append(int(i))
        offset += len(idx)  # the next label's remainder starts where this one's ended
    return [np.asarray(sorted(f)) for f in folds]


# ------------------------------------------------------------------------------- candidates


def _merge(base: dict[str, Any], fixed: dict[str, Any], **change: Any) -> dict[str, Any]:
    """`base` with `change` applied, the caller's fixed settings always winning."""
    return {**base, **change, **fixed}


def _unique(cands: list[dict[str, Any]]) -> list[dict[str, Any]]:
    seen, out = set(), []
    for c in cands:
        key = tuple(sorted(c.items()))
        if key not in seen:
            seen.add(key)
            out.append(c)
    return out


def _state_ladder(frames: float, topology: str) -> list[int]:
    """Numbers of states worth trying for sequences of about `frames` frames."""
    if topology == "ergodic":
        return [3, 5, 8, 12]
    top = max(3, int(frames // 2))
    return [s for s in (3, 5, 8, 12, 16, 24, 32) if s <= top] or [3]


def _frames(lengths: list[int], resample: int) -> float:
    """Median length in frames after resampling."""
    return float(np.median(lengths)) / (downsample_factor(lengths, resample) if resample else 1)


def _middle_states(frames: float, topology: str) -> int:
    if topology == "ergodic":
        return 5
    return int(np.clip(round(frames / 4), 3, 16))


def structure_candidates(lengths: list[int], fixed: dict[str, Any]) -> list[dict[str, Any]]:
    """Stage 1: every features x standardisation x topology (x resampling) combination."""
    median = float(np.median(lengths))
    resamples = [0, RESAMPLE_TARGET] if median > LONG else [0]
    out = []
    for resample in resamples:
        for topology in ("left-right", "ergodic"):
            for feats in ("raw", "both", "velocity"):
                for std in ("global", "sequence"):
                    base = {**FALLBACK, "topology": topology, "features": feats, "standardise": std,
                            "resample": resample}
                    cand = _merge(base, fixed)
                    if "n_states" not in fixed:
                        cand["n_states"] = _middle_states(_frames(lengths, cand["resample"]), cand["topology"])
                    out.append(cand)
    return _unique(out)


def size_candidates(best: list[dict[str, Any]], lengths: list[int], fixed: dict[str, Any]) -> list[dict[str, Any]]:
    """Stage 2: the state ladder for each of the best structures."""
    if "n_states" in fixed:
        return []
    out = []
    for b in best:
        for s in _state_ladder(_frames(lengths, b["resample"]), b["topology"]):
            out.append(_merge(b, fixed, n_states=s))
    return _unique(out)


def emission_candidates(best: dict[str, Any], fixed: dict[str, Any]) -> list[dict[str, Any]]:
    """Stage 3: full covariances and discrete codebooks around the best candidate so far."""
    out = [_merge(best, fixed, emission="gaussian", covariance="full")]
    out += [_merge(best, fixed, emission="discrete", n_symbols=k) for k in (8, 16, 32)]
    return _unique(out)


# ------------------------------------------------------------------------------- evaluation


def _fold_scores(seqs: list[np.ndarray], labels: list[str], config: dict[str, Any], test: np.ndarray,
                 seed: int) -> tuple[int, float]:
    """Correct held-out predictions and their summed margin for one candidate and fold."""
    from learning.actions.hmm import HMMClassifier

    held = set(test.tolist())
    train = [i for i in range(len(seqs)) if i not in held]
    clf = HMMClassifier(**config, seed=seed, n_restarts=CV_RESTARTS, n_iter=CV_ITER)
    clf.fit([seqs[i] for i in train], [labels[i] for i in train], calibrate=False)
    ll = clf.log_likelihood_matrix([seqs[i] for i in test])
    frames = np.array([seqs[i].shape[0] for i in test], dtype=float)
    truth = np.array([clf.labels.index(labels[i]) if labels[i] in clf.labels else -1 for i in test])
    correct = int(np.sum(np.argmax(ll, axis=1) == truth))
    per_frame = ll / frames[:, None]
    own = per_frame[np.arange(len(test)), truth]
    other = np.where(np.arange(ll.shape[1])[None, :] == truth[:, None], -np.inf, per_frame).max(axis=1)
    return correct, float(np.sum(own - other))


def _run_chunk(payload: tuple[list[np.ndarray], list[str], list[tuple[dict[str, Any], np.ndarray]], int]
               ) -> list[tuple[int, float]]:
    """Worker: every (candidate, fold) of one chunk, on data sent once per chunk."""
    seqs, labels, jobs, seed = payload
    return [_fold_scores(seqs, labels, cfg, test, seed) for cfg, test in jobs]


def evaluate(seqs: list[np.ndarray], labels: list[str], candidates: list[dict[str, Any]],
             folds: list[np.ndarray], *, seed: int, workers: int, stage: str) -> list[Trial]:
    """Cross-validate every candidate on `folds`; Trials in candidate order."""
    from domains.workers import in_worker, worker_pool

    jobs = [(c, f) for c in candidates for f in folds]
    n_chunks = min(len(jobs), 4 * workers) if workers > 1 and not in_worker() else 1
    # Round-robin chunks: the costly candidates (many states, full covariances) spread out.
    chunks = [jobs[i::n_chunks] for i in range(n_chunks)]
    results: dict[int, tuple[int, float]] = {}
    if n_chunks == 1:
        for i, r in enumerate(_run_chunk((seqs, labels, jobs, seed))):
            results[i] = r
    else:
        with worker_pool(workers, blas_threads=1, import_main=False) as pool:
            futures = [pool.submit(_run_chunk, (seqs, labels, chunk, seed)) for chunk in chunks]
            for c, fut in enumerate(futures):
                for j, r in enumerate(fut.result()):
                    results[c + j * n_chunks] = r
    trials = []
    for ci, cand in enumerate(candidates):
        per = [results[ci * len(folds) + fi] for fi in range(len(folds))]
        accs = tuple(r[0] / len(f) for r, f in zip(per, folds, strict=True))
        n = sum(len(f) for f in folds)
        trials.append(Trial(dict(cand), sum(r[0] for r in per) / n, sum(r[1] for r in per) / n, accs, stage))
    return trials


def _ranked(trials: list[Trial]) -> list[Trial]:
    """Best first: accuracy, then margin, then the order tried (stable sort)."""
    return sorted(trials, key=lambda t: (-round(t.accuracy, 9), -t.margin))


# ------------------------------------------------------------------------------- search


def select(seqs: list[np.ndarray], labels: list[str], *, fixed: dict[str, Any], seed: int = 0,
           workers: int | None = None, progress: Any = None) -> Selection:
    """The settings (those not in `fixed`) with the best stratified CV accuracy on these data."""
    from domains.workers import default_workers

    t0 = time.perf_counter()
    counts = {lb: labels.count(lb) for lb in set(labels)}
    if len(counts) < 2:
        raise InputError(f"need sequences of at least two labels, got {sorted(counts)}")
    k = min(FOLDS, min(counts.values()))
    if k < 2:
        config = _merge(FALLBACK, fixed)
        return Selection(config, float("nan"), (), 0, tuple(sorted(fixed)), (), time.perf_counter() - t0)
    workers = default_workers() if workers is None else workers
    folds = stratified_folds(labels, k, seed)
    lengths = [s.shape[0] for s in seqs]
    tried: list[Trial] = []

    def run(cands: list[dict[str, Any]], stage: str) -> list[Trial]:
        new = [c for c in cands if all(c != t.config for t in tried)]
        if progress is not None:
            progress(stage, len(new))
        tried.extend(evaluate(seqs, labels, new, folds, seed=seed, workers=workers, stage=stage) if new else [])
        return _ranked(tried)

    ranked = run(structure_candidates(lengths, fixed), "structure")
    ranked = run(size_candidates([t.config for t in ranked[:2]], lengths, fixed), "size")
    ranked = run(emission_candidates(ranked[0].config, fixed), "emission")
    best = ranked[0]
    return Selection(best.config, best.accuracy, best.folds, k, tuple(sorted(fixed)), tuple(ranked),
                     time.perf_counter() - t0)
