"""The high-level Bayesian model (paper 3.3.2, Eq. 8-13): HMM likelihoods fused with objects.

P(A | ψa, ψp, ψt) ∝ P(ψa | λA) · Σm Σn P(A | Pm, Tn) · P(Pm | ψp) · P(Tn | ψt)

P(A | P, T) is counted from the trainer's object/action sequences and smoothed by backing off
to P(A | T) when a tool is involved (tool evidence ranks above part evidence, paper 4.2), and
to P(A | P) when none is (actions without a tool use part evidence only). P(P | ψp) and
P(T | ψt) come from the recognisers' confusion matrices: the share of decisions ψ that were
really P. HMM log-likelihoods are tempered by the classifier's calibrated temperature so the
HMM and the object evidence are weighed by how reliable each has proved.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from domains.errors import InputError
from learning.actions.hmm import SPOT_WINDOW, HMMClassifier

#: The tool slot of an action done by hand; as a decision: nothing was there to recognise.
NO_TOOL = "none"
#: A decision: an object was scanned (the cloud has points) but none was recognised in it.
#: Kept apart from NO_TOOL because a missed tool is evidence for the tools the recogniser
#: misses, never for the bare hand.
UNKNOWN = "unknown"


def _tool_key(tool: str | None) -> str:
    return NO_TOOL if tool is None or tool == "" else str(tool)


@dataclass(frozen=True)
class Confusion:
    """A recogniser's confusion counts: `matrix[i, j]` = times true `labels[i]` was decided `labels[j]`."""

    labels: tuple[str, ...]
    matrix: np.ndarray

    def __post_init__(self) -> None:
        m = np.asarray(self.matrix, dtype=float)
        if m.shape != (len(self.labels), len(self.labels)) or np.any(m < 0):
            raise InputError(f"confusion matrix must be non-negative {len(self.labels)}x{len(self.labels)}, got {m.shape}")
        object.__setattr__(self, "matrix", m)

    @classmethod
    def from_pairs(cls, pairs: Iterable[tuple[str | None, str | None]], labels: Sequence[str]) -> Confusion:
        """Count (true, decided) pairs; None stands for 'none' (no object / nothing found)."""
        labs = tuple(labels)
        idx = {k: i for i, k in enumerate(labs)}
        m = np.zeros((len(labs), len(labs)))
        for true, dec in pairs:
            t, d = _tool_key(true), _tool_key(dec)
            for k in (t, d):
                if k not in idx:
                    raise InputError(f"unknown label '{k}' in confusion pairs; known: {', '.join(labs)}")
            m[idx[t], idx[d]] += 1
        return cls(labs, m)

    def _alpha(self, alpha: float | None) -> float:
        # Perks' prior by default: one pseudo-count per row spread over its cells, so a row of
        # 20 scans keeps ~95 % of its mass where it was measured.
        return 1.0 / len(self.labels) if alpha is None else float(alpha)

    def given_decision(self, decision: str | None, alpha: float | None = None) -> dict[str, float]:
        """P(true | decided = decision): the decision's column, smoothed by `alpha` pseudo-counts."""
        d = _tool_key(decision)
        if d not in self.labels:
            raise InputError(f"unknown decision '{d}'; known: {', '.join(self.labels)}")
        col = self.matrix[:, self.labels.index(d)] + self._alpha(alpha)
        col = col / col.sum()
        return {k: float(v) for k, v in zip(self.labels, col, strict=True)}

    def likelihood(self, decision: str | None, alpha: float | None = None) -> dict[str, float]:
        """P(decided = decision | true) for every true label (rows smoothed by `alpha`
        pseudo-counts per cell; default 1/n_labels)."""
        d = _tool_key(decision)
        if d not in self.labels:
            raise InputError(f"unknown decision '{d}'; known: {', '.join(self.labels)}")
        m = self.matrix + self._alpha(alpha)
        rows = m / m.sum(axis=1, keepdims=True)
        return {k: float(v) for k, v in zip(self.labels, rows[:, self.labels.index(d)], strict=True)}

    def accuracy(self) -> dict[str, float]:
        """Per true label, the share decided correctly."""
        rows = self.matrix.sum(axis=1)
        return {k: float(self.matrix[i, i] / rows[i]) if rows[i] else float("nan")
                for i, k in enumerate(self.labels)}


@dataclass(frozen=True)
class ActionPriors:
    """P(A | P, T) counted from training (action, part, tool) steps, and the recognisers' confusions."""

    actions: tuple[str, ...]
    parts: tuple[str, ...]
    tools: tuple[str, ...]  # includes NO_TOOL
    counts: np.ndarray  # (n_actions, n_parts, n_tools)
    alpha: float = 1.0
    part_confusion: Confusion | None = None
    tool_confusion: Confusion | None = None
    _table: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        c = np.asarray(self.counts, dtype=float)
        if c.shape != (len(self.actions), len(self.parts), len(self.tools)):
            raise InputError("counts must be (n_actions, n_parts, n_tools)")
        object.__setattr__(self, "counts", c)
        object.__setattr__(self, "_table", self._smoothed())

    @classmethod
    def from_sequences(
        cls,
        sequences: Iterable[Iterable[tuple[str, str, str | None]]],
        *,
        actions: Sequence[str] | None = None,
        parts: Sequence[str] | None = None,
        tools: Sequence[str | None] | None = None,
        alpha: float = 1.0,
        part_confusion: Confusion | None = None,
        tool_confusion: Confusion | None = None,
    ) -> ActionPriors:
        """Count (action, part, tool) steps of the training tasks; tool None = by hand."""
        steps = [(str(a), str(p), _tool_key(t)) for seq in sequences for a, p, t in seq]
        if not steps:
            raise InputError("no training steps to count action priors from")
        acts = tuple(actions) if actions is not None else tuple(sorted({s[0] for s in steps}))
        prts = tuple(parts) if parts is not None else tuple(sorted({s[1] for s in steps}))
        tls_raw = [_tool_key(t) for t in tools] if tools is not None else sorted({s[2] for s in steps})
        tls = tuple(dict.fromkeys([*tls_raw, NO_TOOL]))
        counts = np.zeros((len(acts), len(prts), len(tls)))
        for a, p, t in steps:
            for name, vocab, what in ((a, acts, "action"), (p, prts, "part"), (t, tls, "tool")):
                if name not in vocab:
                    raise InputError(f"unknown {what} '{name}' in training steps; known: {', '.join(vocab)}")
            counts[acts.index(a), prts.index(p), tls.index(t)] += 1
        return cls(acts, prts, tls, counts, alpha, part_confusion, tool_confusion)

    def _smoothed(self) -> np.ndarray:
        """P(A | P, T) as (n_parts, n_tools, n_actions) with tool-first back-off."""
        a = self.alpha
        c = self.counts  # (A, P, T)
        n_act = c.shape[0]
        p_a = (c.sum(axis=(1, 2)) + 1.0) / (c.sum() + n_act)  # P(A)
        c_at = c.sum(axis=1)  # (A, T)
        p_a_t = (c_at + a * p_a[:, None]) / (c_at.sum(axis=0) + a)[None, :]  # P(A|T)
        c_ap = c.sum(axis=2)  # (A, P)
        p_a_p = (c_ap + a * p_a[:, None]) / (c_ap.sum(axis=0) + a)[None, :]  # P(A|P)
        table = np.empty((c.shape[1], c.shape[2], n_act))
        none = self.tools.index(NO_TOOL)
        for ti in range(c.shape[2]):
            for pi in range(c.shape[1]):
                # With a tool, back off to what that tool is used for; by hand, to the part.
                back = p_a_p[:, pi] if ti == none else p_a_t[:, ti]
                cnt = c[:, pi, ti]
                table[pi, ti] = (cnt + a * back) / (cnt.sum() + a)
        return table

    def p_action(self, part: str, tool: str | None) -> dict[str, float]:
        """P(A | P=part, T=tool) for every action."""
        pi, ti = self._index(part, tool)
        return {k: float(v) for k, v in zip(self.actions, self._table[pi, ti], strict=True)}

    def _index(self, part: str, tool: str | None) -> tuple[int, int]:
        t = _tool_key(tool)
        if part not in self.parts:
            raise InputError(f"unknown part '{part}'; known: {', '.join(self.parts)}")
        if t not in self.tools:
            raise InputError(f"unknown tool '{t}'; known: {', '.join(self.tools)}")
        return self.parts.index(part), self.tools.index(t)

    def object_prior(
        self, part_probs: Mapping[str, float] | None, tool_probs: Mapping[str | None, float] | None
    ) -> np.ndarray:
        """Σm Σn P(A | Pm, Tn) P(Pm | ψp) P(Tn | ψt) as an (n_actions,) array (Eq. 10-12)."""
        wp = self._weights(part_probs, self.parts, "part", default=None)
        wt = self._weights(tool_probs, self.tools, "tool", default=NO_TOOL)
        return np.einsum("p,t,pta->a", wp, wt, self._table)

    def _weights(
        self, probs: Mapping[Any, float] | None, vocab: tuple[str, ...], what: str, default: str | None
    ) -> np.ndarray:
        w = np.zeros(len(vocab))
        skip = {UNKNOWN} | ({NO_TOOL} if what == "part" else set())
        if probs and all((_tool_key(k) if what == "tool" else str(k)) in skip for k in probs):
            return np.full(len(vocab), 1.0 / len(vocab))  # only "nothing recognised": every one alike
        if not probs:
            if default is None:
                return np.full(len(vocab), 1.0 / len(vocab))  # no evidence: every one alike
            w[vocab.index(default)] = 1.0
            return w
        for k, v in probs.items():
            key = _tool_key(k) if what == "tool" else str(k)
            if key in skip:
                continue  # "nothing recognised" is not a part or tool; the rest share its mass
            if key not in vocab:
                raise InputError(f"unknown {what} '{key}'; known: {', '.join(vocab)}")
            if not np.isfinite(v) or v < 0:
                raise InputError(f"{what} probability for '{key}' must be >= 0, got {v}")
            w[vocab.index(key)] += float(v)
        if w.sum() <= 0:
            raise InputError(f"{what} probabilities sum to zero")
        return w / w.sum()

    def evidence(
        self, part_decision: str | None, tool_decision: str | None
    ) -> tuple[dict[str, float], dict[str | None, float]]:
        """P(P | ψp), P(T | ψt) for the recognisers' decisions.

        Bayes' rule on the confusion matrices' rows, P(ψ | P) P(P), with how often each part and
        tool (or the bare hand) occurs in the training steps as P(P), P(T): calibration scans
        show every object equally often, the task does not.
        """
        if self.part_confusion is None or self.tool_confusion is None:
            raise InputError("these priors carry no recogniser confusion matrices")
        parts = self._posterior(self.part_confusion, part_decision, self.parts, self.counts.sum(axis=(0, 2)))
        tools_s = self._posterior(self.tool_confusion, tool_decision, self.tools, self.counts.sum(axis=(0, 1)))
        tools: dict[str | None, float] = {k: v for k, v in tools_s.items()}
        return parts, tools

    @staticmethod
    def _posterior(
        conf: Confusion, decision: str | None, vocab: tuple[str, ...], counts: np.ndarray
    ) -> dict[str, float]:
        like = conf.likelihood(decision)
        base = (counts + 1.0) / (counts.sum() + len(vocab))
        post = {k: like[k] * float(base[i]) for i, k in enumerate(vocab) if k in like}
        total = sum(post.values())
        if total <= 0:
            raise InputError("recogniser confusion matrix and priors share no label")
        return {k: v / total for k, v in post.items()}


#: Pseudo-counts tried by `select_alpha`.
ALPHA_GRID: tuple[float, ...] = (0.01, 0.03, 0.1, 0.3, 1.0, 3.0)


def select_alpha(
    sequences: Sequence[Sequence[tuple[str, str, str | None]]],
    *,
    actions: Sequence[str] | None = None,
    parts: Sequence[str] | None = None,
    tools: Sequence[str | None] | None = None,
    grid: Sequence[float] = ALPHA_GRID,
) -> float:
    """The back-off pseudo-count of P(A | P, T) that best predicts held-out training tasks.

    Leave-one-task-out: each task's (action | part, tool) steps are scored under the counts
    of the other tasks; the alpha of highest mean log-probability wins (ties: the larger).
    """
    tasks = [list(t) for t in sequences]
    if len(tasks) < 2:
        raise InputError("choosing the smoothing needs at least two training tasks")
    if not grid or any(not np.isfinite(a) or a <= 0 for a in grid):
        raise InputError(f"alpha grid must be positive numbers, got {list(grid)}")
    acts = actions if actions is not None else sorted({s[0] for t in tasks for s in t})
    prts = parts if parts is not None else sorted({s[1] for t in tasks for s in t})
    best, best_val = float(grid[0]), -np.inf
    for a in sorted(grid, reverse=True):
        total, n = 0.0, 0
        for i in range(len(tasks)):
            rest = tasks[:i] + tasks[i + 1 :]
            pri = ActionPriors.from_sequences(rest, actions=acts, parts=prts, tools=tools, alpha=float(a))
            for act, part, tool in tasks[i]:
                if _tool_key(tool) not in pri.tools:
                    continue  # a tool only this task used: nothing to predict it from
                total += float(np.log(max(pri.p_action(part, tool)[act], 1e-300)))
                n += 1
        val = total / max(n, 1)
        if val > best_val + 1e-12:
            best, best_val = float(a), val
    return best


class ActionRecognizer:
    """HMM action likelihoods fused with part and tool evidence; real-time spotting."""

    def __init__(
        self, hmm: HMMClassifier, priors: ActionPriors | None = None, *,
        rest_posture: Any | None = None,
    ) -> None:
        """`rest_posture` (k,): the trainer's rest posture; when given, every stream is shifted
        so its own rest posture (seen in its idle periods) lands on it before scoring."""
        if not hmm.labels:
            raise InputError("the HMM classifier is not trained")
        if priors is not None:
            missing = [a for a in hmm.labels if a not in priors.actions]
            if missing:
                raise InputError(f"priors know no action {missing}; known: {', '.join(priors.actions)}")
        self.hmm = hmm
        self.priors = priors
        self.labels = list(hmm.labels)
        self.rest_posture: np.ndarray | None = None
        if rest_posture is not None:
            r = np.asarray(rest_posture, dtype=float).reshape(-1)
            if r.shape[0] != hmm.n_channels or not np.all(np.isfinite(r)):
                raise InputError(f"rest posture must be {hmm.n_channels} finite values, got {r.shape[0]}")
            self.rest_posture = r

    def align(self, angles: Any, rate_hz: float = 20.0) -> np.ndarray:
        """The stream with its rest posture moved onto the trainer's (unchanged without one).

        A person's posture offset (how they hold the arm, where the tracker puts the joints) is
        a constant shift of every angle; removing it from the stream's own idle periods is the
        per-subject normalisation that makes one trainer's models fit other people.
        """
        from learning.actions.spotting import rest_posture

        a = np.asarray(angles, dtype=float)
        if self.rest_posture is None or a.ndim != 2 or a.shape[1] != self.rest_posture.shape[0]:
            return a
        mine = rest_posture(a, rate_hz)
        return a if mine is None else a + (self.rest_posture - mine)[None, :]

    def log_prior(
        self, part_probs: Mapping[str, float] | None, tool_probs: Mapping[str | None, float] | None
    ) -> np.ndarray:
        """log of the object term of Eq. 10 over the HMM's labels (zeros without priors)."""
        if self.priors is None:
            return np.zeros(len(self.labels))
        prior = self.priors.object_prior(part_probs, tool_probs)
        order = [self.priors.actions.index(a) for a in self.labels]
        p = prior[order]
        return np.log(np.maximum(p / p.sum(), 1e-300))

    def posterior_from_logliks(self, logliks: np.ndarray, log_prior: np.ndarray) -> np.ndarray:
        """Posterior (..., n_labels) from HMM log-likelihoods (..., n_labels) and a log prior."""
        s = self.hmm.temperature * logliks + log_prior
        s = s - s.max(axis=-1, keepdims=True)
        e = np.exp(s)
        return e / e.sum(axis=-1, keepdims=True)

    def posterior(
        self,
        window: Any,
        part_probs: Mapping[str, float] | None = None,
        tool_probs: Mapping[str | None, float] | None = None,
    ) -> dict[str, float]:
        """P(A | ψa, ψp, ψt) for one window (T,k) of the stream (Eq. 8-13)."""
        ll = self.hmm.log_likelihoods(window)
        arr = np.array([ll[a] for a in self.labels])
        post = self.posterior_from_logliks(arr, self.log_prior(part_probs, tool_probs))
        return {a: float(p) for a, p in zip(self.labels, post, strict=True)}

    def window_decisions(
        self,
        angles: np.ndarray,
        part_probs: Mapping[str, float] | None = None,
        tool_probs: Mapping[str | None, float] | None = None,
        window: int = SPOT_WINDOW,
        rate_hz: float = 20.0,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Per sliding window (step 1): decided label index (-1 = no action) and posteriors."""
        ll = self.hmm.window_log_likelihoods(self.align(angles, rate_hz), window=window)
        return self.decisions_from_logliks(ll, part_probs, tool_probs, window=window)

    def decisions_from_logliks(
        self,
        ll: np.ndarray,
        part_probs: Mapping[str, float] | None = None,
        tool_probs: Mapping[str | None, float] | None = None,
        window: int = SPOT_WINDOW,
    ) -> tuple[np.ndarray, np.ndarray]:
        """`window_decisions` from precomputed window log-likelihoods (n_windows, n_labels)."""
        thr = np.array([self.hmm.thresholds[a] for a in self.labels])
        missed = np.all(ll / window < thr[None, :], axis=1)
        post = self.posterior_from_logliks(ll, self.log_prior(part_probs, tool_probs)[None, :])
        best = np.argmax(post, axis=1)
        return np.where(missed, -1, best), post

    def spot(
        self,
        stream: Any,
        part_probs: Mapping[str, float] | None = None,
        tool_probs: Mapping[str | None, float] | None = None,
        *,
        window: int = SPOT_WINDOW,
        min_frames: int = 10,
    ) -> list[Any]:
        """Segment a continuous stream into actions and no-action (None) spans."""
        from learning.actions.spotting import spot

        return spot(self, stream, part_probs, tool_probs, window=window, min_frames=min_frames)
