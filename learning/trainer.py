"""The simulated trainer every action model is learned from: its rest posture.

The spotter moves each stream's own rest posture (seen in its idle periods) onto the trainer's
before the HMMs score it (`ActionRecognizer(rest_posture=...)`). Table 3 and `pad learn` take
the trainer's posture from here, so both normalise streams the same way.
"""

from __future__ import annotations

import numpy as np

from learning.actions.spotting import rest_posture
from perception.sim.human import ACTIONS, simulate_session

#: Training sessions of the trainer (two actions each) whose idle periods give its rest posture.
REST_SESSIONS = 10


def trainer_rest_posture(subject: int = 0, seed: int = 0, sessions: int = REST_SESSIONS) -> np.ndarray | None:
    """(k,) median rest posture of `subject` over `sessions` simulated sessions; None if none rests."""
    rests = []
    for k in range(sessions):
        acts = [ACTIONS[k % len(ACTIONS)], ACTIONS[(k + 4) % len(ACTIONS)]]
        session = simulate_session(acts, subject=subject, seed=seed * 10_000 + 5000 + k)
        r = rest_posture(session.angles)
        if r is not None:
            rests.append(r)
    return np.median(np.stack(rests), axis=0) if rests else None
