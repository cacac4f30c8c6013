"""Tables 2 and 3: the protocol runs end to end, deterministically, and reports like the paper."""

from __future__ import annotations

from pathlib import Path

import pytest

from learning.reproduce import ACTIONS, TABLE2, TABLE3, TEST_SUBJECTS, run


def _small_specs() -> list[dict]:
    specs = [s for s in TABLE2.trials(True, 0) if s["test_subject"] == TEST_SUBJECTS[0]]
    return [{**s, "n": 1, "train_per_action": 3, "evidence": "paper-table1"} for s in specs]


def test_trial_specs_cover_every_subject_and_action_with_own_seed() -> None:
    specs = TABLE3.trials(False, 7)
    assert len(specs) == len(TEST_SUBJECTS) * len(ACTIONS)
    assert all(s["n"] == 50 and s["seed"] == 7 for s in specs)
    assert {(s["test_subject"], s["action"]) for s in specs} == {(t, a) for t in TEST_SUBJECTS for a in ACTIONS}


def test_runs_deterministically_and_summarises_like_the_paper(tmp_path: Path) -> None:
    specs = _small_specs()
    results = [run(s) for s in specs]
    assert run(specs[0]) == results[0]
    for r in results:
        assert len(r["hmm"]) == len(r["bayes"]) == 1
        assert r["hmm"][0] in (*ACTIONS, "missed")
        part, psi_p, tool, psi_t = r["decisions"][0]
        assert isinstance(part, str)
    s2, s3 = TABLE2.summarize(results), TABLE3.summarize(results)
    assert "missed" in s2["markdown"] and "paper" in s3["markdown"]
    assert set(s3["accuracy_bayes"]) == set(ACTIONS)
    for a in ACTIONS:
        assert sum(s2["hmm"][a].values()) == pytest.approx(1.0)
    paths = TABLE3.plot(s3, tmp_path)
    assert paths and all(p.suffix == ".png" and p.stat().st_size > 1000 for p in paths)


def test_training_gives_the_trainers_rest_posture_and_a_chosen_smoothing() -> None:
    import numpy as np

    from learning.actions.bayes import ALPHA_GRID
    from learning.reproduce import train

    trained = train(0, 0, 3, "paper-table1")
    rest = trained.rest_posture
    assert rest is not None and rest.shape == (4,) and np.all(np.isfinite(rest))
    assert trained.priors.alpha in ALPHA_GRID
