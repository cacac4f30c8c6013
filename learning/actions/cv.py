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


def fold_scores(seqs: list[np.ndarray], labels: list[str], config: dict[str, Any], test: np.ndarray,
                seed: int) -> tuple[int, float]:
    """Correct held-out predictions and their summed margin for one candidate and fold.

    The margin of a held-out sequence is the per-frame log-likelihood of its true label's
    model minus the best other model's: how clearly it was right (or wrong).
    """
    from learning.actions.hmm import HMMClassifier

    held = set(test.tolist())
    train = [i for i in range(len(seqs)) if i not in held]
    clf = HMMClassifier(**config, seed=seed, n_restarts=CV_RESTARTS, n_iter=CV_ITER)
    try:
        clf.fit([seqs[i] for i in train], [labels[i] for i in train], calibrate=False)
    except InputError:  # EM failed on this fold's data: the candidate gets nothing right
        return 0, -FAILED_MARGIN * len(test)
    ll = clf.log_likelihood_matrix([seqs[i] for i in test])
    frames = np.array([seqs[i].shape[0] for i in test], dtype=float)
    truth = np.array([clf.labels.index(labels[i]) for i in test])
    correct = int(np.sum(np.argmax(ll, axis=1) == truth))
    per_frame = np.maximum(ll, -1e300) / frames[:, None]
    own = per_frame[np.arange(len(test)), truth]
    other = np.where(np.arange(ll.shape[1])[None, :] == truth[:, None], -np.inf, per_frame).max(axis=1)
    return correct, float(np.sum(np.clip(own - other, -FAILED_MARGIN / 2, FAILED_MARGIN / 2)))


def _run_chunk(payload: tuple[list[np.ndarray], list[str], list[tuple[dict[str, Any], np.ndarray]], int]
               ) -> list[tuple[int, float]]:
    """Worker: every (candidate, fold) of one chunk, on data sent once per chunk."""
    seqs, labels, jobs, seed = payload
    return [fold_scores(seqs, labels, cfg, test, seed) for cfg, test in jobs]


def evaluate(seqs: list[np.ndarray], labels: list[str], candidates: list[dict[str, Any]],
             folds: list[np.ndarray], *, seed: int, stage: str, pool: Executor | None = None,
             workers: int = 1) -> list[Trial]:
    """Cross-validate every candidate on `folds` (in `pool` when given); Trials in candidate order."""
    jobs = [(c, f) for c in candidates for f in folds]
    n_chunks = min(len(jobs), 3 * workers) if pool is not None else 1
    # Round-robin chunks: the costly candidates (many states, full covariances) spread out.
    chunks = [jobs[i::n_chunks] for i in range(n_chunks)]
    results: dict[int, tuple[int, float]] = {}
    if pool is None:
        results = dict(enumerate(_run_chunk((seqs, labels, jobs, seed))))
    else:
        futures = [pool.submit(_run_chunk, (seqs, labels, chunk, seed)) for chunk in chunks]
        for c, fut in enumerate(futures):
            for j, r in enumerate(fut.result()):
                results[c + j * n_chunks] = r
    n = sum(len(f) for f in folds)
    trials = []
    for ci, cand in enumerate(candidates):
        per = [results[ci * len(folds) + fi] for fi in range(len(folds))]
        accs = tuple(r[0] / len(f) for r, f in zip(per, folds, strict=True))
        trials.append(Trial(dict(cand), sum(r[0] for r in per) / n, sum(r[1] for r in per) / n, accs, stage))
    return trials
