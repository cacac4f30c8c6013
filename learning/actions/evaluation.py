"""How a trained classifier does on labelled test data: accuracy, confusion matrix, recall.

Rows of the confusion matrix are the true labels, columns the predicted ones, both in the
model's label order; a test label the model was never trained on is refused (it could only
ever be wrong, silently).
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from domains.errors import InputError
from domains.files import write_atomic
from learning.actions.data import LabelledSequences


@dataclass(frozen=True)
class Evaluation:
    """Counts of (true, predicted) over a test set, with the figures derived from them."""

    labels: tuple[str, ...]
    matrix: np.ndarray  # (L, L) int: matrix[i, j] = true labels[i] predicted labels[j]
    source: str

    @property
    def n(self) -> int:
        """Test sequences."""
        return int(self.matrix.sum())

    @property
    def accuracy(self) -> float:
        """Share of test sequences predicted right."""
        return float(np.trace(self.matrix) / max(self.n, 1))

    @property
    def recall(self) -> dict[str, float | None]:
        """Per label: share of its test sequences predicted right (None: no test sequence)."""
        rows = self.matrix.sum(axis=1)
        return {lb: (float(self.matrix[i, i] / rows[i]) if rows[i] else None) for i, lb in enumerate(self.labels)}

    def to_json(self) -> dict[str, Any]:
        """A JSON-able summary."""
        return {"source": self.source, "n": self.n, "accuracy": round(self.accuracy, 4),
                "labels": list(self.labels), "confusion": self.matrix.astype(int).tolist(),
                "recall": {k: (None if v is None else round(v, 4)) for k, v in self.recall.items()}}

    def markdown(self) -> str:
        """The confusion matrix (counts) with per-label recall, as a markdown table."""
        head = "| true \\ predicted | " + " | ".join(self.labels) + " | recall |"
        rule = "|---" * (len(self.labels) + 2) + "|"
        rows = []
        for i, lb in enumerate(self.labels):
            r = self.recall[lb]
            cells = " | ".join(str(int(v)) if v else "–" for v in self.matrix[i])
            rows.append(f"| **{lb}** | {cells} | {'–' if r is None else f'{r:.3f}'} |")
        return "\n".join([f"Accuracy **{self.accuracy:.4f}** on {self.n} sequences ({self.source}).", "",
                          head, rule, *rows]) + "\n"


def evaluate(clf: Any, data: LabelledSequences) -> Evaluation:
    """Predict every test sequence with `clf` (a trained HMMClassifier) and count."""
    labels = tuple(clf.labels)
    unknown = sorted(set(data.labels) - set(labels))
    if unknown:
        raise InputError(f"{data.source}: labels {unknown} are not among the model's {list(labels)}")
    pred = clf.predict(list(data.sequences))
    idx = {lb: i for i, lb in enumerate(labels)}
    m = np.zeros((len(labels), len(labels)), dtype=int)
    for t, p in zip(data.labels, pred, strict=True):
        m[idx[t], idx[p]] += 1
    return Evaluation(labels, m, data.source)


def plot_confusion(ev: Evaluation, path: Path, title: str = "") -> Path:
    """A PNG heat map of the row-normalised confusion matrix (recall on the diagonal)."""
    from matplotlib.figure import Figure

    rows = ev.matrix.sum(axis=1, keepdims=True)
    frac = np.where(rows > 0, ev.matrix / np.maximum(rows, 1), 0.0)
    n = len(ev.labels)
    size = max(3.5, 0.45 * n + 2.0)
    fig = Figure(figsize=(size + 0.8, size))
    ax = fig.add_subplot(1, 1, 1)
    im = ax.imshow(frac, vmin=0, vmax=1, cmap="viridis")
    ax.set_xticks(range(n), ev.labels, rotation=45, ha="right", fontsize=8)
    ax.set_yticks(range(n), ev.labels, fontsize=8)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    if n <= 20:
        for i in range(n):
            for j in range(n):
                if ev.matrix[i, j]:
                    ax.text(j, i, str(int(ev.matrix[i, j])), ha="center", va="center", fontsize=7,
                            color="black" if frac[i, j] > 0.5 else "white")
    ax.set_title(title or f"accuracy {ev.accuracy:.3f} (n = {ev.n})", fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label="share of the true label")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    return write_atomic(path, buf.getvalue())
