"""Stratified k-fold cross-validation of HMMClassifier settings, in the project's worker pool.

Candidates x folds are independent fits; they run in `domains.workers.worker_pool` (spawned
processes that skip the caller's main script, so plain scripts work) in round-robin chunks,
each chunk receiving the data once. Results do not depend on the number of workers.
"""

from __future__ import annotations

from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass
from typing import Any

import numpy as np

from domains.errors import InputError

#: EM restarts and iterations of a candidate's fold fits (the final fit uses the classifier's).
CV_RESTARTS = 1
CV_ITER = 20
#: Margin per held-out sequence of a candidate whose fit failed (worse than any real one).
FAILED_MARGIN = 1e6


@dataclass(frozen=True)
class Trial:
    """One candidate's cross-validated result: accuracy, margin, per-fold accuracy, stage."""

    config: dict[str, Any]
    accuracy: float
    margin: float
    folds: tuple[float, ...]
    stage: str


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


@dataclass(frozen=True)
class FoldResult:
    """One candidate on one fold: correct predictions, summed margin, held-out scores.

    `scores` (n_test, n_labels): per-frame log-likelihood of each held-out sequence under each
    label's model (labels sorted), minus the row's best: what model averaging adds up.
    """

    correct: int
    margin: float
    scores: np.ndarray


def fold_scores(seqs: list[np.ndarray], labels: list[str], config: dict[str, Any], test: np.ndarray,
                seed: int) -> FoldResult:
    """Held-out predictions of one candidate trained on the other folds.

    The margin of a held-out sequence is the per-frame log-likelihood of its true label's
    model minus the best other model's: how clearly it was right (or wrong). Frames are those
    the model sees (after resampling).
    """
    from learning.actions.hmm import HMMClassifier

    names = sorted(set(labels))
    held = set(test.tolist())
    train = [i for i in range(len(seqs)) if i not in held]
    truth = np.array([names.index(labels[i]) for i in test])
    clf = HMMClassifier(**config, seed=seed, n_restarts=CV_RESTARTS, n_iter=CV_ITER)
    try:
        clf.fit([seqs[i] for i in train], [labels[i] for i in train], calibrate=False)
    except InputError:  # EM failed on this fold's data: the candidate gets nothing right
        failed = np.zeros((len(test), len(names)))
        failed[np.arange(len(test)), truth] = -FAILED_MARGIN
        return FoldResult(0, -FAILED_MARGIN * len(test), failed)
    ll = np.full((len(test), len(names)), -np.inf)
    ll[:, [names.index(lb) for lb in clf.labels]] = clf.log_likelihood_matrix([seqs[i] for i in test])
    frames = np.array([-(-seqs[i].shape[0] // clf.factor) for i in test], dtype=float)
    per_frame = np.clip(np.maximum(ll, -1e300) / frames[:, None], -FAILED_MARGIN / 2, None)
    per_frame -= per_frame.max(axis=1, keepdims=True)
    correct = int(np.sum(np.argmax(per_frame, axis=1) == truth))
    own = per_frame[np.arange(len(test)), truth]
    other = np.where(np.arange(len(names))[None, :] == truth[:, None], -np.inf, per_frame).max(axis=1)
    return FoldResult(correct, float(np.sum(np.clip(own - other, -FAILED_MARGIN / 2, FAILED_MARGIN / 2))),
                      per_frame)


def _run_chunk(payload: tuple[list[np.ndarray], list[str], list[tuple[dict[str, Any], np.ndarray]], int]
               ) -> list[FoldResult]:
    """Worker: every (candidate, fold) of one chunk, on data sent once per chunk."""
    seqs, labels, jobs, seed = payload
    return [fold_scores(seqs, labels, cfg, test, seed) for cfg, test in jobs]


def run_folds(seqs: list[np.ndarray], labels: list[str], jobs: list[tuple[dict[str, Any], np.ndarray]], *,
              seed: int, pool: Executor | None = None, workers: int = 1) -> list[FoldResult]:
    """`fold_scores` of every (candidate, held-out fold) job (in `pool` when given), in job order."""
    if not jobs:
        return []
    n_chunks = min(len(jobs), 3 * workers) if pool is not None else 1
    # Round-robin chunks: the costly candidates (many states, full covariances) spread out.
    chunks = [jobs[i::n_chunks] for i in range(n_chunks)]
    if pool is None:
        return _run_chunk((seqs, labels, jobs, seed))
    results: dict[int, FoldResult] = {}
    futures = [pool.submit(_run_chunk, (seqs, labels, chunk, seed)) for chunk in chunks]
    for c, fut in enumerate(futures):
        for j, r in enumerate(fut.result()):
            results[c + j * n_chunks] = r
    return [results[i] for i in range(len(jobs))]


def trial(config: dict[str, Any], per_fold: Sequence[FoldResult], folds: Sequence[np.ndarray],
          stage: str) -> Trial:
    """The Trial of a candidate from its results on `folds` (any subset of the folds)."""
    n = sum(len(f) for f in folds)
    accs = tuple(r.correct / len(f) for r, f in zip(per_fold, folds, strict=True))
    return Trial(dict(config), sum(r.correct for r in per_fold) / n, sum(r.margin for r in per_fold) / n, accs,
                 stage)


def held_out_scores(per_fold: Sequence[FoldResult], folds: Sequence[np.ndarray], n: int) -> np.ndarray:
    """(n, n_labels): every sequence scored by the fold that held it out."""
    held = np.zeros((n, per_fold[0].scores.shape[1]))
    for r, f in zip(per_fold, folds, strict=True):
        held[f] = r.scores
    return held
