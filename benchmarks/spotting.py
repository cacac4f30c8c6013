"""Spotting throughput: how many times faster than real time a 20 Hz stream is segmented.

Run: .venv/bin/python benchmarks/spotting.py [--minutes M]
Prints one row per model setting: stream length, wall time, x real time (one core).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

# Sibling scripts (benchmarks/perception.py) must not shadow the packages of the same name.
_here = Path(__file__).resolve().parent
sys.path = [p for p in sys.path if Path(p or ".").resolve() != _here] + [str(_here.parent)]

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core, as the target says
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from learning.actions import ActionRecognizer, HMMClassifier  # noqa: E402
from learning.actions.spotting import rest_posture  # noqa: E402
from learning.reproduce import PARTS, TOOLS  # noqa: E402
from perception.sim.human import ACTIONS, simulate_action, simulate_session, simulate_task_sequences  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--minutes", type=float, default=10.0, help="length of the test stream")
    args = ap.parse_args()
    from learning.actions import ActionPriors

    seqs, labels = [], []
    for a in ACTIONS:
        for j in range(8):
            seqs.append(simulate_action(a, subject=0, seed=j))
            labels.append(a)
    n_actions = max(1, int(args.minutes * 60 / 9))  # ~9 s per action with idle
    rng = np.random.default_rng(0)
    session = simulate_session([ACTIONS[i] for i in rng.integers(0, 9, n_actions)], subject=1, seed=0)
    stream = session.stream
    seconds = float(stream.t[-1] - stream.t[0])
    priors = ActionPriors.from_sequences(simulate_task_sequences(20), actions=ACTIONS, parts=PARTS, tools=TOOLS)
    # The trainer's rest posture: streams are aligned onto it before scoring (as in Table 3).
    trainer = simulate_session([ACTIONS[0], ACTIONS[4]], subject=0, seed=5000)
    rest = rest_posture(trainer.angles)
    print(f"stream: {len(stream)} samples at 20 Hz = {seconds:.0f} s, {n_actions} actions")
    print(f"{'setting':<44} {'states':>6} {'wall s':>8} {'x real time':>12} {'segments':>9}")
    for name, clf in (
        ("paper: discrete ergodic raw", HMMClassifier.paper()),
        ("gaussian left-right raw", HMMClassifier(
            n_states=6, n_symbols=8, emission="gaussian", topology="left-right", features="raw",
            covariance="diag", standardise="global", resample=0, paths=1)),
    ):
        clf.n_restarts = 1
        clf.fit(seqs, labels, calibrate=False)
        rec = ActionRecognizer(clf, priors, rest_posture=rest)
        rec.spot(stream.angles[:200], {"bolt": 1.0}, {"hammer": 1.0})  # warm-up
        t0 = time.perf_counter()
        segs = rec.spot(stream, {"bolt": 1.0}, {"hammer": 1.0})
        wall = time.perf_counter() - t0
        print(f"{name:<44} {clf.n_states:>6} {wall:>8.3f} {seconds / wall:>12.0f} {len(segs):>9}")


if __name__ == "__main__":
    main()
