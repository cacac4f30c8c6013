"""Object evidence (ψp, ψt) for the Bayesian action model, behind one provider interface.

A provider answers "what did the recogniser decide for a scan of this object?" and "how does
the recogniser err?" (its confusion matrix, measured on calibration scans whose seeds are
disjoint from the evaluation's). Two providers:

- `RecognizerEvidence`: runs a `perception.recognition.Recognizer` on a scan made by a given
  scan function (the simulated rig) and caches each outcome per (object, scan seed), so a
  1800-trial evaluation recognises each scan once.
- `ConfusionEvidence`: draws decisions from a confusion matrix measured elsewhere (used when the
  recogniser cannot be run; reports must say so).

Ground truth enters only as the object that is physically scanned, never as the decision.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from domains.errors import InputError
from domains.files import write_atomic
from learning.actions.bayes import NO_TOOL, Confusion

KINDS = ("part", "tool")


class EvidenceProvider(Protocol):
    """Where ψp and ψt come from."""

    name: str

    def decide(self, object_id: str | None, kind: str, seed: int) -> str | None:
        """The recogniser's decision for one scan (seed) of `object_id` (None: nothing shown)."""
        ...

    def confusion(self, kind: str) -> Confusion:
        """The recogniser's confusion counts for `kind` ("part" or "tool")."""
        ...


def _check_kind(kind: str) -> None:
    if kind not in KINDS:
        raise InputError(f"unknown evidence kind '{kind}'; known: {', '.join(KINDS)}")


class ConfusionEvidence:
    """Decisions drawn from the rows of measured confusion matrices."""

    def __init__(self, part: Confusion, tool: Confusion, *, name: str = "confusion-matrix") -> None:
        self._conf = {"part": part, "tool": tool}
        self.name = name

    def decide(self, object_id: str | None, kind: str, seed: int) -> str | None:
        """Sample a decision from the true object's row (seeded)."""
        _check_kind(kind)
        conf = self._conf[kind]
        key = NO_TOOL if object_id is None else object_id
        if key not in conf.labels:
            raise InputError(f"unknown {kind} '{key}'; known: {', '.join(conf.labels)}")
        row = conf.matrix[conf.labels.index(key)]
        if row.sum() <= 0:
            raise InputError(f"no confusion counts for {kind} '{key}'")
        rng = np.random.default_rng([int(seed), 31, conf.labels.index(key)])
        dec = conf.labels[int(rng.choice(len(row), p=row / row.sum()))]
        return None if dec == NO_TOOL else dec

    def confusion(self, kind: str) -> Confusion:
        """The matrix decisions are drawn from."""
        _check_kind(kind)
        return self._conf[kind]


ScanFn = Callable[[str, int], Any]  # (object id, seed) -> scene cloud (CONTRACTS.md §6)


class RecognizerEvidence:
    """Runs a recogniser on simulated scans; outcomes cached per (object, seed)."""

    def __init__(
        self,
        recognizer: Any,
        scan: ScanFn,
        *,
        parts: Sequence[str],
        tools: Sequence[str],
        calibration_seeds: Sequence[int] = tuple(range(10_000, 10_020)),
        cache_file: str | os.PathLike[str] | None = None,
        name: str = "recognizer",
    ) -> None:
        self.recognizer = recognizer
        self.scan = scan
        self.parts = tuple(parts)
        self.tools = tuple(tools)
        self.calibration_seeds = tuple(calibration_seeds)
        self.name = name
        self._cache_file = Path(cache_file) if cache_file is not None else None
        self._cache: dict[str, str | None] = {}
        if self._cache_file is not None and self._cache_file.is_file():
            try:
                data = json.loads(self._cache_file.read_text(encoding="utf-8"))
                self._cache = {str(k): (None if v is None else str(v)) for k, v in data.items()}
            except (json.JSONDecodeError, AttributeError):
                self._cache = {}  # a damaged cache is rebuilt, never trusted
        self._confusions: dict[str, Confusion] = {}

    def _vocab(self, kind: str) -> tuple[str, ...]:
        return self.parts if kind == "part" else self.tools

    def decide(self, object_id: str | None, kind: str, seed: int) -> str | None:
        """Best detection of the kind's objects in a scan of `object_id`; None if none."""
        _check_kind(kind)
        if object_id is None:
            return None  # nothing in the hand: the tool recogniser sees no tool
        if object_id not in self._vocab(kind):
            raise InputError(f"unknown {kind} '{object_id}'; known: {', '.join(self._vocab(kind))}")
        key = f"{kind}/{object_id}/{int(seed)}"
        if key not in self._cache:
            detections = self.recognizer.find(self.scan(object_id, int(seed)))
            vocab = set(self._vocab(kind))
            best = next((d.name for d in detections if d.name in vocab), None)
            self._cache[key] = best
            if self._cache_file is not None:
                write_atomic(self._cache_file, json.dumps(self._cache, sort_keys=True))
        return self._cache[key]

    def confusion(self, kind: str) -> Confusion:
        """Confusion counts measured on the calibration seeds (nothing found -> 'none')."""
        _check_kind(kind)
        if kind not in self._confusions:
            labels = (*self._vocab(kind), NO_TOOL)
            pairs = [
                (obj, self.decide(obj, kind, s)) for obj in self._vocab(kind) for s in self.calibration_seeds
            ]
            if kind == "tool":
                pairs += [(None, None)] * len(self.calibration_seeds)  # bare hand: no tool scanned
            self._confusions[kind] = Confusion.from_pairs(pairs, labels)
        return self._confusions[kind]


def confusion_from_accuracy(
    accuracy: Mapping[str, float], *, n: int = 100, similar: Mapping[str, Sequence[str]] | None = None,
    none_label: bool = True,
) -> Confusion:
    """A confusion matrix with the given per-object accuracy; errors go to `similar` objects.

    For use when no recogniser can be run: the source of the accuracies must be reported.
    """
    labels = (*accuracy, NO_TOOL) if none_label else tuple(accuracy)
    m = np.zeros((len(labels), len(labels)))
    for i, k in enumerate(accuracy):
        hit = int(round(accuracy[k] * n))
        m[i, i] = hit
        others = list((similar or {}).get(k, ())) or [x for x in accuracy if x != k]
        miss = n - hit
        if none_label:  # a fifth of the errors: nothing recognised
            m[i, labels.index(NO_TOOL)] += miss // 5
            miss -= miss // 5
        for j, o in enumerate(others):
            m[i, labels.index(o)] += miss // len(others) + (1 if j < miss % len(others) else 0)
    if none_label:
        m[labels.index(NO_TOOL), labels.index(NO_TOOL)] = n
    return Confusion(labels, m)
