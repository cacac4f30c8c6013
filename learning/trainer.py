"""Training action models from data; the simulated demonstrator is one source of that data.

Training takes labelled recordings (`learning.actions.data.LabelledSequences`: a `.ts` file, a
DATA/<label>/ folder, or the simulated trainer below) and a configured `HMMClassifier`.
The spotter also needs the trainer's rest posture: each stream's own rest posture (seen in its
idle periods) is moved onto it before the HMMs score it (`ActionRecognizer(rest_posture=...)`).
It is read from streams that show the trainer resting: recordings with idle periods, or the
simulated trainer's sessions. Table 3 and `pad learn` take both from here, so they train and
normalise streams the same way.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from domains.errors import InputError
from learning.actions.data import LabelledSequences, read_labelled
from learning.actions.spotting import rest_posture

#: Training sessions of the trainer (two actions each) whose idle periods give its rest posture.
REST_SESSIONS = 10
#: Instances per action of the simulated trainer (paper 3.3.1: "20 sets of training data").
PER_ACTION = 20


def simulated_actions(subject: int = 0, seed: int = 0, per_action: int = PER_ACTION) -> LabelledSequences:
    """The simulated trainer's action instances: `per_action` of each action, each its own seed."""
    from perception.sim.human import ACTIONS, simulate_action
    from perception.skeleton import PAPER_CHANNELS

    seqs, labels = [], []
    for ai, action in enumerate(ACTIONS):
        for j in range(per_action):
            seqs.append(simulate_action(action, subject=subject, seed=seed * 10_000 + ai * 100 + j))
            labels.append(action)
    return LabelledSequences(tuple(seqs), tuple(labels), PAPER_CHANNELS,
                             f"simulated trainer (subject {subject}, seed {seed}, {per_action} per action)")


def simulated_rest_streams(subject: int = 0, seed: int = 0, sessions: int = REST_SESSIONS) -> list[np.ndarray]:
    """Joint angles of `sessions` simulated two-action sessions of `subject` (idle at both ends)."""
    from perception.sim.human import ACTIONS, simulate_session

    out = []
    for k in range(sessions):
        acts = [ACTIONS[k % len(ACTIONS)], ACTIONS[(k + 4) % len(ACTIONS)]]
        out.append(simulate_session(acts, subject=subject, seed=seed * 10_000 + 5000 + k).angles)
    return out


def rest_posture_of(streams: Sequence[np.ndarray]) -> np.ndarray | None:
    """(k,) median rest posture over the streams that show rest; None if none does."""
    rests = [r for r in (rest_posture(np.asarray(s, dtype=float)) for s in streams) if r is not None]
    return np.median(np.stack(rests), axis=0) if rests else None


def trainer_rest_posture(subject: int = 0, seed: int = 0, sessions: int = REST_SESSIONS) -> np.ndarray | None:
    """The simulated trainer's rest posture, from its simulated sessions."""
    return rest_posture_of(simulated_rest_streams(subject, seed, sessions))


def training_data(source: str | os.PathLike[str] | LabelledSequences | None = None, *, seed: int = 0,
                  per_action: int = PER_ACTION) -> LabelledSequences:
    """Labelled training data from a `.ts` file or DATA/<label>/ folder, as given, or (None)
    the simulated trainer."""
    if source is None:
        return simulated_actions(0, seed, per_action)
    if isinstance(source, LabelledSequences):
        return source
    return read_labelled(source)


def train_actions(data: LabelledSequences, classifier: Any,
                  progress: Callable[[str, int], None] | None = None) -> Any:
    """Fit `classifier` (an HMMClassifier, configured or auto) on `data`; returns it.
    `progress(stage, n)`: called as each stage of the settings' selection starts."""
    if len(data.label_set) < 2:
        raise InputError(f"{data.source}: need recordings of at least two labels, found {data.label_set}")
    if progress is None:  # any classifier with fit(sequences, labels)
        return classifier.fit(list(data.sequences), list(data.labels))
    return classifier.fit(list(data.sequences), list(data.labels), progress=progress)
