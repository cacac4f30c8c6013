"""The action models `pad learn` and `pad demo` spot with, and the object evidence they use.

The paper-configured HMMs trained on the simulated trainer (cached by a digest of the code that
trains them), the Bayesian recogniser over them (paper Eq. 8-13), the recognised objects as
evidence ψp, ψt, and the re-decision of a bare-hand step once its part is known.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from domains.errors import InputError
from domains.vocabulary import TOOL_FOR_ACTION

if TYPE_CHECKING:
    from learning.induce import RecognisedObject, SpottedAction

#: Bumped when how trained_hmm trains changes in a way the source digest would not show.
MODEL_VERSION = 2
#: Modules whose code decides the trained HMMs: their source is part of the cache key.
_MODEL_SOURCES = ("learning.actions.hmm", "learning.actions.em", "learning.actions.forward",
                  "learning.actions.features", "learning.actions.quantize", "learning.trainer",
                  "perception.sim.human", "domains.vocabulary")


def model_version() -> str:
    """Cache tag of trained_hmm's models: MODEL_VERSION and a digest of the code that trains them."""
    import hashlib
    import importlib.util

    h = hashlib.sha256(f"v{MODEL_VERSION}".encode())
    for name in _MODEL_SOURCES:
        spec = importlib.util.find_spec(name)
        origin = None if spec is None else spec.origin
        h.update(name.encode())
        if origin is not None and Path(origin).is_file():
            h.update(Path(origin).read_bytes())
    return f"v{MODEL_VERSION}-{h.hexdigest()[:12]}"


def trained_hmm(seed: int = 0, cache_dir: str | os.PathLike[str] | None = None, per_action: int = 20,
                data: Any = None) -> Any:
    """The paper-configured HMMs trained on `data` (LabelledSequences, a `.ts` file or a
    DATA/<label>/ folder; default: the simulated trainer, subject 0, ``per_action`` each).

    Trained on the simulated trainer, the model is cached: a hit loads
    ``cache_dir/actions-paper-s<seed>-n<per_action>-<model_version()>`` (JSON + npz), the
    version changing with the training and simulator code so a model trained by older code is
    never reused; a miss trains and writes it. Other data are trained on every call. Nothing
    is downloaded.
    """
    from learning.actions.hmm import HMMClassifier
    from learning.trainer import train_actions, training_data

    key = f"actions-paper-s{seed}-n{per_action}-{model_version()}"
    folder = None if cache_dir is None or data is not None else Path(cache_dir) / key
    if folder is not None and (folder / "model.json").is_file():
        try:
            return HMMClassifier.load(folder)
        except InputError:
            pass  # a stale or broken cache entry: retrain over it
    hmm = train_actions(training_data(data, seed=seed, per_action=per_action), HMMClassifier.paper(seed=seed))
    if folder is not None:
        hmm.save(folder)
    return hmm


def action_recognizer(hmm: Any, seed: int = 0) -> Any:
    """ActionRecognizer as Table 3 measures it: P(A | P, T) counted from the simulated trainer's
    task sequences (back-off chosen on them), streams moved onto the trainer's rest posture."""
    from domains.vocabulary import ACTIONS, PART_IDS, TOOL_IDS
    from learning.actions.bayes import ActionPriors, ActionRecognizer, select_alpha
    from learning.trainer import trainer_rest_posture
    from perception.sim.human import simulate_task_sequences
    from perception.skeleton import PAPER_CHANNELS

    tasks = simulate_task_sequences(40, seed=seed)
    alpha = select_alpha(tasks, actions=ACTIONS, parts=PART_IDS, tools=TOOL_IDS)
    priors = ActionPriors.from_sequences(tasks, actions=ACTIONS, parts=PART_IDS, tools=TOOL_IDS, alpha=alpha)
    rest = getattr(hmm, "rest_posture", None)
    if rest is None and hmm.n_channels == len(PAPER_CHANNELS):  # a model of the simulated trainer's angles
        rest = trainer_rest_posture(0, seed)
    return ActionRecognizer(hmm, priors, rest_posture=rest)


def object_evidence(objects: Sequence[RecognisedObject]) -> tuple[dict[str, float], dict[str | None, float]]:
    """ψp, ψt for spotting: the recognised parts, and tools plus 'by hand', weighted by confidence."""
    from domains.vocabulary import PART_IDS, TOOL_IDS

    parts = {o.name: max(o.confidence, 1e-3) for o in objects if o.kind == "part" and o.name in PART_IDS}
    tools: dict[str | None, float] = {o.name: max(o.confidence, 1e-3) for o in objects
                                      if o.kind == "tool" and o.name in TOOL_IDS}
    tools[None] = 1.0
    return parts, tools


def part_relabeler(priors: Any) -> Callable[[SpottedAction, str], tuple[str, float]]:
    """relabel(action, part) for :func:`induce`: bare-hand actions re-decided with the step's part.

    Only an action without a tool (inserting, aligning: they move alike) is re-decided, among
    the bare-hand actions, by its segment's mean window posterior times P(A | part, by hand)
    from the priors (Eq. 10 with the part now known); a tool action keeps its label, the tool
    evidence having decided it already.
    """
    bare = [a for a, t in TOOL_FOR_ACTION.items() if t is None]

    def relabel(act: SpottedAction, part: str) -> tuple[str, float]:
        if TOOL_FOR_ACTION.get(act.action) is not None or not act.posteriors:
            return act.action, act.confidence
        try:
            p_a = priors.p_action(part, None)
        except InputError:  # a part the priors do not know: no new evidence
            return act.action, act.confidence
        score = {a: act.posteriors.get(a, 0.0) * p_a.get(a, 0.0) for a in bare}
        total = sum(score.values())
        if total <= 0:
            return act.action, act.confidence
        best = max(score, key=lambda a: score[a])
        return best, float(score[best] / total)

    return relabel
