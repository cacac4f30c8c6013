"""Choosing HMM settings by stratified k-fold cross-validation on the training data."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from domains.errors import InputError
from learning.actions.hmm import HMMClassifier

#: The settings compared when defaults are chosen (docs/actions.md has the measured numbers).
CANDIDATES: tuple[dict[str, Any], ...] = (
    {"n_states": 10, "n_symbols": 8, "emission": "discrete", "topology": "ergodic", "features": "raw"},
    {"n_states": 6, "n_symbols": 8, "emission": "discrete", "topology": "left-right", "features": "raw"},
    {"n_states": 6, "emission": "gaussian", "topology": "ergodic", "features": "raw"},
    {"n_states": 6, "emission": "gaussian", "topology": "left-right", "features": "raw"},
    {"n_states": 6, "emission": "gaussian", "topology": "ergodic", "features": "velocity"},
    {"n_states": 6, "emission": "gaussian", "topology": "left-right", "features": "velocity"},
)


@dataclass(frozen=True)
class CVResult:
    """Mean held-out accuracy of one setting, and per fold."""

    config: dict[str, Any]
    accuracy: float
    folds: tuple[float, ...]


def stratified_folds(labels: Sequence[str], k: int, seed: int) -> list[np.ndarray]:
    """k disjoint index sets, each label spread evenly over them."""
    rng = np.random.default_rng(seed)
    folds: list[list[int]] = [[] for _ in range(k)]
    for label in sorted(set(labels)):
        idx = np.flatnonzero(np.asarray(labels) == label)
        rng.shuffle(idx)
        for j, i in enumerate(idx):
            folds[j % k].append(int(i))
    return [np.asarray(sorted(f)) for f in folds]


def cross_validate(
    sequences: Sequence[Any],
    labels: Sequence[str],
    configs: Sequence[dict[str, Any]] = CANDIDATES,
    *,
    folds: int = 3,
    seed: int = 0,
) -> list[CVResult]:
    """Held-out accuracy of each setting, best first."""
    labels = [str(x) for x in labels]
    if len(labels) != len(sequences):
        raise InputError(f"mismatched lengths: {len(sequences)} sequences, {len(labels)} labels")
    counts = {lb: labels.count(lb) for lb in set(labels)}
    if min(counts.values()) < folds:
        raise InputError(f"cross-validation with {folds} folds needs >= {folds} sequences per label; got {counts}")
    split = stratified_folds(labels, folds, seed)
    out = []
    for cfg in configs:
        accs = []
        for f in range(folds):
            test = set(split[f].tolist())
            tr = [i for i in range(len(labels)) if i not in test]
            clf = HMMClassifier(**{**cfg, "seed": seed}).fit(
                [sequences[i] for i in tr], [labels[i] for i in tr], calibrate=False
            )
            pred = clf.predict([sequences[i] for i in split[f]])
            accs.append(float(np.mean([p == labels[i] for p, i in zip(pred, split[f], strict=True)])))
        out.append(CVResult(dict(cfg), float(np.mean(accs)), tuple(accs)))
    out.sort(key=lambda r: -r.accuracy)
    return out
