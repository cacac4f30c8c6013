"""Paper Tables 2 (HMM only) and 3 (HMM + Bayesian object fusion) on the simulated demonstrator.

Protocol (paper 4.2): HMMs and the object/action priors are trained on one subject (0); four
other subjects (1-4) each perform every action 50 times (`quick`: 6). Each trial is a short
continuous session (idle, approach, action, retreat, idle); the spotter runs over the whole
stream (moved onto the trainer's rest posture, seen in the stream's own idle periods) and the
trial's decision is the action of highest mean posterior over the frames of the true action
span, "missed" when most of them were judged "no action". Object evidence for Table 3 comes
from an evidence provider (`learning.evidence`): the recogniser's decision on a scan of the
part and of the tool in use, never the ground truth.

A trial spec is one (test subject, action) batch with its own seed; training is cached per
process by (train subject, seed) and is deterministic, so results do not depend on workers.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from domains.errors import InputError
from domains.reproduce import Table
from learning.actions.bayes import NO_TOOL, ActionPriors, ActionRecognizer, Confusion, select_alpha
from learning.actions.hmm import SPOT_WINDOW, HMMClassifier
from learning.actions.spotting import segment_vote
from learning.evidence import ConfusionEvidence, EvidenceProvider, confusion_from_accuracy
from learning.trainer import simulated_actions, train_actions, trainer_rest_posture
from perception.sim.human import (
    ACTION_PARTS,
    ACTION_TOOL,
    ACTIONS,
    simulate_session,
    simulate_task_sequences,
)

PARTS: tuple[str, ...] = ("baseboard", "bolt", "nut", "screw")
TOOLS: tuple[str, ...] = ("hammer", "screwdriver", "wrench", "saw", "drill", "wood-planer", "g-clamp")
TRAIN_SUBJECT = 0
TEST_SUBJECTS = (1, 2, 3, 4)
TRAIN_PER_ACTION = 20  # paper 3.3.1: "each model is trained with 20 sets of training data"
TRIALS = 50
QUICK_TRIALS = 6
SCAN_SEEDS = 6  # distinct evaluation scans per object; outcomes are reused across trials
#: Scans on which the recogniser's confusion matrices are measured (disjoint from evaluation).
CALIBRATION_SEEDS: tuple[int, ...] = tuple(range(1000, 1020))
#: Evidence providers by name: the real recogniser on the simulated rig, or (when it cannot
#: run) decisions drawn from the paper's Table 1 accuracies.
EVIDENCE = ("recognizer", "paper-table1")
MISSED = "missed"

#: Paper Table 2 / Table 3 accuracies per action.
PAPER_HMM = {
    "hammering": 0.90, "screwing": 0.75, "wrenching": 0.93, "sawing": 0.66, "drilling": 0.89,
    "rasping": 0.62, "fixing": 0.72, "inserting": 0.86, "aligning": 0.87,
}
PAPER_BAYES = {
    "hammering": 0.94, "screwing": 0.95, "wrenching": 0.98, "sawing": 0.96, "drilling": 0.95,
    "rasping": 0.92, "fixing": 0.92, "inserting": 0.91, "aligning": 0.90,
}
#: Paper Table 1 recognition accuracy (used only by the fallback evidence provider).
PAPER_TABLE1 = {
    "saw": 0.92, "g-clamp": 0.93, "drill": 0.95, "wood-planer": 0.92, "hammer": 0.97,
    "screwdriver": 0.87, "wrench": 0.88, "bolt": 0.85, "screw": 0.86, "nut": 0.87, "baseboard": 0.89,
}
#: Which objects the fallback provider confuses with which (alike in shape).
_SIMILAR = {
    "bolt": ("screw", "nut"), "screw": ("bolt",), "nut": ("bolt",), "baseboard": ("nut",),
    "saw": ("wood-planer",), "wood-planer": ("saw",), "screwdriver": ("drill", "wrench"),
    "drill": ("screwdriver",), "wrench": ("g-clamp", "hammer"), "g-clamp": ("wrench",),
    "hammer": ("wrench",),
}


@dataclass(frozen=True)
class Trained:
    """Everything learned from the training subject."""

    hmm: HMMClassifier
    priors: ActionPriors
    evidence: EvidenceProvider
    rest_posture: np.ndarray | None = None  # the trainer's, from the trainer's idle periods


def fallback_evidence() -> ConfusionEvidence:
    """Evidence drawn from the paper's Table 1 accuracies (when no recogniser can run)."""
    part = confusion_from_accuracy({k: PAPER_TABLE1[k] for k in PARTS}, similar=_SIMILAR, none_label=False)
    tool = confusion_from_accuracy({k: PAPER_TABLE1[k] for k in TOOLS}, similar=_SIMILAR)
    return ConfusionEvidence(part, tool, name="paper-table1-confusion")


def evidence_cache_file() -> Path:
    """Where recognition outcomes per (object, scan seed) are kept between runs."""
    from platformdirs import user_cache_dir

    from perception.recognition import VERSION

    return Path(user_cache_dir("pad")) / "evidence" / f"recognition-v{VERSION}.json"


def evidence_provider(name: str = "recognizer") -> EvidenceProvider:
    """The evidence provider called `name` (see EVIDENCE)."""
    if name == "recognizer":
        from learning.evidence import rig_provider

        return rig_provider(PARTS, TOOLS, calibration_seeds=CALIBRATION_SEEDS, cache_file=evidence_cache_file())
    if name == "paper-table1":
        return fallback_evidence()
    raise InputError(f"unknown evidence provider '{name}'; known: {', '.join(EVIDENCE)}")


@functools.lru_cache(maxsize=4)
def train(
    train_subject: int = TRAIN_SUBJECT, seed: int = 0, per_action: int = TRAIN_PER_ACTION,
    evidence: str = "recognizer",
) -> Trained:
    """HMMs (paper configuration) and object/action priors learned from one subject."""
    hmm = train_actions(simulated_actions(train_subject, seed, per_action), HMMClassifier.paper(seed=seed))
    provider = evidence_provider(evidence)
    rest = trainer_rest_posture(train_subject, seed)
    tasks = simulate_task_sequences(40, seed=seed)
    priors = ActionPriors.from_sequences(
        tasks,
        actions=ACTIONS,
        parts=PARTS,
        tools=TOOLS,
        alpha=select_alpha(tasks, actions=ACTIONS, parts=PARTS, tools=TOOLS),
        part_confusion=provider.confusion("part"),
        tool_confusion=provider.confusion("tool"),
    )
    return Trained(hmm, priors, provider, rest)


def trials(quick: bool, seed: int) -> list[dict[str, Any]]:
    """One spec per (test subject, action), each with its own seed."""
    n = QUICK_TRIALS if quick else TRIALS
    return [
        {"train_subject": TRAIN_SUBJECT, "test_subject": s, "action": a, "n": n, "seed": seed,
         "train_per_action": TRAIN_PER_ACTION, "evidence": "recognizer"}
        for s in TEST_SUBJECTS
        for a in ACTIONS
    ]


def run(spec: dict[str, Any]) -> dict[str, Any]:
    """Run one batch of trials: HMM-only and Bayesian decisions per trial."""
    trained = train(int(spec["train_subject"]), int(spec["seed"]),
                    int(spec.get("train_per_action", TRAIN_PER_ACTION)),
                    str(spec.get("evidence", "recognizer")))
    action, subject, base = str(spec["action"]), int(spec["test_subject"]), int(spec["seed"])
    ai = ACTIONS.index(action)
    hmm_only = ActionRecognizer(trained.hmm, None, rest_posture=trained.rest_posture)
    bayes = ActionRecognizer(trained.hmm, trained.priors, rest_posture=trained.rest_posture)
    labels = hmm_only.labels
    out_hmm: list[str] = []
    out_bayes: list[str] = []
    psi: list[list[str | None]] = []
    for j in range(int(spec["n"])):
        trial_seed = ((base * 10 + subject) * 100 + ai) * 1000 + j
        rng = np.random.default_rng([trial_seed, 77])
        parts = ACTION_PARTS[action]
        names = list(parts)
        w = np.array([parts[k] for k in names])
        part = names[int(rng.choice(len(names), p=w / w.sum()))]
        tool = ACTION_TOOL[action]
        scan_seed = int(rng.integers(SCAN_SEEDS))
        psi_p = trained.evidence.decide(part, "part", scan_seed)
        psi_t = trained.evidence.decide(tool, "tool", scan_seed)
        part_probs, tool_probs = trained.priors.evidence(psi_p, psi_t)
        session = simulate_session([action], subject=subject, seed=trial_seed)
        start, end, _ = session.segments[0]
        n_frames = session.angles.shape[0]
        runs: list[tuple[ActionRecognizer, list[str], Any, Any]] = [
            (hmm_only, out_hmm, None, None),
            (bayes, out_bayes, part_probs, tool_probs),
        ]
        ll = trained.hmm.window_log_likelihoods(bayes.align(session.angles), window=SPOT_WINDOW)  # shared
        for rec, sink, pp, tp in runs:
            dec, post = rec.decisions_from_logliks(ll, pp, tp, window=SPOT_WINDOW)
            k = segment_vote(dec, start, end, n_frames, SPOT_WINDOW, posteriors=post)
            sink.append(MISSED if k < 0 else labels[k])
        psi.append([part, psi_p, tool, psi_t])
    return {**spec, "hmm": out_hmm, "bayes": out_bayes, "decisions": psi,
            "evidence_provider": trained.evidence.name, "temperature": trained.hmm.temperature}


def _confusion(results: list[dict[str, Any]], key: str) -> dict[str, dict[str, float]]:
    cols = [*ACTIONS, MISSED]
    table: dict[str, dict[str, float]] = {}
    for a in ACTIONS:
        decs = [d for r in results if r["action"] == a for d in r[key]]
        n = max(len(decs), 1)
        table[a] = {c: sum(d == c for d in decs) / n for c in cols}
    return table


def _markdown_confusion(title: str, conf: dict[str, dict[str, float]], paper: dict[str, float]) -> str:
    cols = [*ACTIONS, MISSED]
    lines = [f"**{title}**", "", "| test type | " + " | ".join(cols) + " | accuracy | paper |",
             "|---" * (len(cols) + 3) + "|"]
    for a in ACTIONS:
        cells = [f"**{conf[a][c]:.2f}**" if c == a else (f"{conf[a][c]:.2f}" if conf[a][c] > 0 else "–")
                 for c in cols]
        lines.append(f"| {a} | " + " | ".join(cells) + f" | **{conf[a][a]:.2f}** | {paper[a]:.2f} |")
    return "\n".join(lines)


def _evidence_accuracy(results: list[dict[str, Any]]) -> dict[str, float]:
    part = [p == q for r in results for p, q, _, _ in r["decisions"]]
    tool = [t == u for r in results for _, _, t, u in r["decisions"]]
    return {"part": float(np.mean(part)) if part else float("nan"),
            "tool": float(np.mean(tool)) if tool else float("nan")}


def _summary(results: list[dict[str, Any]], which: str) -> dict[str, Any]:
    hmm, bayes = _confusion(results, "hmm"), _confusion(results, "bayes")
    n = {a: sum(len(r["hmm"]) for r in results if r["action"] == a) for a in ACTIONS}
    side = ["| action | paper HMM | ours HMM | paper Bayes | ours Bayes | trials |", "|---|---|---|---|---|---|"]
    for a in ACTIONS:
        side.append(f"| {a} | {PAPER_HMM[a]:.2f} | {hmm[a][a]:.2f} | {PAPER_BAYES[a]:.2f} | {bayes[a][a]:.2f} | {n[a]} |")
    provider = results[0]["evidence_provider"] if results else "?"
    ev = _evidence_accuracy(results)
    main = (_markdown_confusion("Table 2 (ours): recognition accuracy of the HMMs", hmm, PAPER_HMM)
            if which == "hmm" else
            _markdown_confusion("Table 3 (ours): recognition accuracy of the Bayesian model", bayes, PAPER_BAYES))
    md = "\n\n".join([
        main,
        "**HMM only vs. Bayesian, side by side**\n\n" + "\n".join(side),
        f"Object evidence: provider `{provider}`; share of trials whose part / tool decision was "
        f"right: {ev['part']:.2f} / {ev['tool']:.2f}. Train subject {TRAIN_SUBJECT}, test subjects "
        f"{', '.join(map(str, TEST_SUBJECTS))}.",
    ])
    return {
        "table": "table2" if which == "hmm" else "table3",
        "hmm": hmm,
        "bayes": bayes,
        "accuracy_hmm": {a: hmm[a][a] for a in ACTIONS},
        "accuracy_bayes": {a: bayes[a][a] for a in ACTIONS},
        "paper_hmm": PAPER_HMM,
        "paper_bayes": PAPER_BAYES,
        "trials_per_action": n,
        "evidence_provider": provider,
        "evidence_accuracy": ev,
        "temperature": results[0]["temperature"] if results else None,
        "markdown": md,
    }


def summarize_table2(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Table 2: HMM-only confusion matrix (Bayesian beside it)."""
    return _summary(results, "hmm")


def summarize_table3(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Table 3: Bayesian confusion matrix (HMM-only beside it)."""
    return _summary(results, "bayes")


def _heatmap(ax: Any, conf: dict[str, dict[str, float]], title: str) -> None:
    cols = [*ACTIONS, MISSED]
    m = np.array([[conf[a][c] for c in cols] for a in ACTIONS])
    ax.imshow(m, vmin=0, vmax=1, cmap="viridis")
    ax.set_xticks(range(len(cols)), cols, rotation=60, ha="right", fontsize=7)
    ax.set_yticks(range(len(ACTIONS)), ACTIONS, fontsize=7)
    for i in range(m.shape[0]):
        for j in range(m.shape[1]):
            if m[i, j] > 0:
                ax.text(j, i, f"{m[i, j]:.2f}", ha="center", va="center", fontsize=6,
                        color="black" if m[i, j] > 0.5 else "white")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("decision")
    ax.set_ylabel("test type")


def _plot(summary: dict[str, Any], out_dir: Path, name: str) -> list[Path]:
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from domains.files import write_atomic

    fig, axes = plt.subplots(1, 2, figsize=(12, 5.5), constrained_layout=True)
    _heatmap(axes[0], summary["hmm"], "HMM only (Table 2)")
    _heatmap(axes[1], summary["bayes"], "HMM + Bayesian objects (Table 3)")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    path = Path(out_dir) / f"{name}.png"
    write_atomic(path, buf.getvalue())
    return [path]


def plot_table2(summary: dict[str, Any], out_dir: Path) -> list[Path]:
    """Heat maps, HMM-only and Bayesian side by side."""
    return _plot(summary, out_dir, "table2")


def plot_table3(summary: dict[str, Any], out_dir: Path) -> list[Path]:
    """Heat maps, HMM-only and Bayesian side by side."""
    return _plot(summary, out_dir, "table3")


TABLE2 = Table(name="table2", trials=trials, run=run, summarize=summarize_table2, plot=plot_table2)
TABLE3 = Table(name="table3", trials=trials, run=run, summarize=summarize_table3, plot=plot_table3)

__all__ = ["TABLE2", "TABLE3", "Confusion", "NO_TOOL", "train", "run", "trials"]
