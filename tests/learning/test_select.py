"""The auto mode: settings chosen by stratified CV on the training data, never the given ones."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from domains.errors import InputError
from learning.actions import HMMClassifier
from learning.actions.cv import stratified_folds
from learning.actions.select import SETTINGS_TRIED, n_folds


def _offset_signals(n: int, seed: int) -> tuple[list[np.ndarray], list[str]]:
    """Two labels told apart by their shape only: every sequence has its own large offset."""
    rng = np.random.default_rng(seed)
    seqs, labels = [], []
    for _ in range(n):
        for label, f in (("slow", 0.5), ("fast", 1.5)):
            t = np.arange(int(rng.integers(30, 45))) / 20.0
            x = np.sin(2 * np.pi * f * t)[:, None] + rng.normal(0, 6.0) + rng.normal(0, 0.1, (t.size, 1))
            seqs.append(x)
            labels.append(label)
    return seqs, labels


#: Only features, standardisation and states are left to choose: a small, fast search.
NARROW = {"topology": "left-right", "paths": 1, "emission": "gaussian", "covariance": "diag", "resample": 0,
          "n_restarts": 1, "n_iter": 10}


def test_cv_chooses_features_that_ignore_the_offsets_and_never_varies_a_given_setting() -> None:
    seqs, labels = _offset_signals(4, seed=0)
    clf = HMMClassifier(seed=0, workers=1, **NARROW).fit(seqs, labels, calibrate=False)
    sel = clf.selection
    assert sel is not None and sel.n_folds == 4 and sel.trials
    assert clf.features != "raw" or clf.standardise == "sequence"  # raw values carry only the offset
    for t in sel.trials:
        assert all(t.config[k] == v for k, v in NARROW.items() if k in SETTINGS_TRIED)
    assert sel.cv_accuracy == max(t.accuracy for t in sel.trials) == sel.trials[0].accuracy
    test, truth = _offset_signals(10, seed=1)
    acc = np.mean([p == y for p, y in zip(clf.predict(test), truth, strict=True)])
    assert acc >= 0.9
    raw = HMMClassifier(seed=0, **{**NARROW, "features": "raw", "standardise": "global", "n_states": clf.n_states})
    raw_acc = np.mean([p == y for p, y in zip(raw.fit(seqs, labels, calibrate=False).predict(test), truth,
                                              strict=True)])
    assert acc > raw_acc  # the choice mattered


def test_choice_is_deterministic_and_independent_of_workers(tmp_path: Path) -> None:
    seqs, labels = _offset_signals(3, seed=2)
    kw = {**NARROW, "features": "velocity"}
    a = HMMClassifier(seed=5, workers=1, **kw).fit(seqs, labels, calibrate=False)
    b = HMMClassifier(seed=5, workers=2, **kw).fit(seqs, labels, calibrate=False)
    assert a.selection is not None and b.selection is not None
    assert a.config() == b.config()
    assert [t.accuracy for t in a.selection.trials] == [t.accuracy for t in b.selection.trials]
    np.testing.assert_array_equal(a.log_likelihood_matrix(seqs), b.log_likelihood_matrix(seqs))
    a.save(tmp_path / "m")
    meta = json.loads((tmp_path / "m" / "model.json").read_text())
    assert meta["selection"]["cv_accuracy"] == a.selection.cv_accuracy
    back = HMMClassifier.load(tmp_path / "m")
    assert back.selection == a.selection and back.config() == a.config()


def test_a_plain_script_without_a_main_guard_runs_the_parallel_search(tmp_path: Path, repo_root: Path) -> None:
    script = tmp_path / "plain.py"
    script.write_text(textwrap.dedent(f"""
        import numpy as np
        from learning.actions import HMMClassifier
        rng = np.random.default_rng(0)
        seqs = [np.sin(np.arange(30) * f)[:, None] + rng.normal(0, 0.1, (30, 1)) for f in (0.2, 0.6) * 3]
        labels = ["a", "b"] * 3
        clf = HMMClassifier(seed=0, workers=2, **{NARROW!r}, features="raw", standardise="global")
        clf.fit(seqs, labels, calibrate=False)
        print("chosen", clf.n_states)
    """))
    env = {"PYTHONPATH": str(repo_root), "PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1"}
    res = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, timeout=600, env=env)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.count("chosen") == 1  # the workers did not run the script again


def test_too_few_sequences_for_cv_fall_back_to_stated_settings() -> None:
    rng = np.random.default_rng(0)
    seqs = [rng.normal(size=(20, 2)) for _ in range(3)]
    clf = HMMClassifier(seed=0, n_restarts=1, n_iter=5).fit(seqs, ["a", "b", "b"], calibrate=False)
    assert clf.selection is not None and clf.selection.n_folds == 0 and not clf.auto
    assert n_folds(["a", "b", "b"]) == 0 and n_folds(["a", "b"] * 7) == 5 and n_folds(["a", "b"] * 100) == 3


def test_stratified_folds_spread_every_label() -> None:
    labels = ["a"] * 7 + ["b"] * 5
    folds = stratified_folds(labels, 3, seed=0)
    assert sorted(np.concatenate(folds).tolist()) == list(range(12))
    for f in folds:
        got = [labels[i] for i in f]
        assert got.count("a") in (2, 3) and got.count("b") in (1, 2)
    assert [f.tolist() for f in stratified_folds(labels, 3, seed=0)] == [f.tolist() for f in folds]


def test_parallel_paths_need_a_left_right_topology() -> None:
    with pytest.raises(InputError, match="paths=2 needs topology='left-right'"):
        HMMClassifier(topology="ergodic", paths=2)


def test_large_training_sets_are_searched_on_a_stratified_subsample() -> None:
    from learning.actions.select import subsample

    labels = ["a"] * 600 + ["b"] * 300 + ["c"] * 3
    keep = subsample(labels, 300, seed=0)
    got = [labels[i] for i in keep]
    assert got.count("a") == 199 and got.count("b") == 100 and got.count("c") == 3  # shares of 903, >= 3 kept
    assert keep == subsample(labels, 300, seed=0) and keep != subsample(labels, 300, seed=1)


def _shapes(seed: int, per_label: int = 5) -> tuple[list[np.ndarray], list[str]]:
    """Two labels of sine shapes at random phase, gain and length."""
    rng = np.random.default_rng(seed)
    seqs, labels = [], []
    for label, f in (("a", 1.0), ("b", 2.0)):
        for _ in range(per_label):
            t = np.linspace(0, 1, int(rng.integers(40, 70)))
            x = np.sin(2 * np.pi * f * t + rng.normal(0, 0.3)) * rng.uniform(0.5, 2)
            seqs.append(x[:, None] + rng.normal(0, 0.1, (t.size, 1)))
            labels.append(label)
    return seqs, labels


def test_em_keeps_a_chain_it_empties_finite() -> None:
    # Four chains for five sequences: EM hands a chain's sequences to the others, and that
    # chain's states, left without frames, once became 0/0 = NaN and failed every restart.
    for seed in range(3):
        seqs, labels = _shapes(seed)
        clf = HMMClassifier(topology="left-right", paths=4, n_states=8, emission="gaussian", covariance="diag",
                            features="raw", standardise="sequence", resample=0, n_restarts=1, seed=seed)
        ll = clf.fit(seqs, labels, calibrate=False).log_likelihood_matrix(seqs)
        assert np.all(np.isfinite(ll))
        for m in clf.models.values():
            assert m.means is not None and m.covars is not None
            assert np.all(np.isfinite(m.means)) and np.all(np.isfinite(m.covars))


def test_model_average_of_the_best_settings_round_trips_and_refuses_windows(tmp_path: Path) -> None:
    seqs, labels = _shapes(0, per_label=4)
    narrow = {k: v for k, v in NARROW.items() if k != "covariance"}
    clf = HMMClassifier(seed=0, workers=1, members=3, **narrow, features="raw").fit(seqs, labels, calibrate=False)
    sel = clf.selection
    assert sel is not None and sel.members == 3 and len(clf.ensemble) == 2
    assert [m.config() for m in clf.ensemble] == [{**t.config, "seed": 0, "n_restarts": 1, "n_iter": 10}
                                                  for t in sel.trials[1:3]]
    test, truth = _shapes(1, per_label=4)
    ll = clf.log_likelihood_matrix(test)
    par = HMMClassifier(seed=0, workers=2, members=3, **narrow, features="raw").fit(seqs, labels, calibrate=False)
    np.testing.assert_array_equal(par.log_likelihood_matrix(test), ll)  # members fitted in the pool alike
    assert clf.predict(test) == [clf.labels[i] for i in ll.argmax(axis=1)]
    assert np.mean([p == y for p, y in zip(clf.predict(test), truth, strict=True)]) >= 0.75
    clf.save(tmp_path / "m")
    back = HMMClassifier.load(tmp_path / "m")
    assert len(back.ensemble) == 2 and back.selection == sel
    np.testing.assert_allclose(back.log_likelihood_matrix(test), ll)
    with pytest.raises(InputError, match="members=1"):
        back.window_log_likelihoods(test[0])
    with pytest.raises(InputError, match="members=3 averages"):  # nothing left to search: nothing to average
        HMMClassifier(members=3, **HMMClassifier.paper().config())


def test_racing_drops_the_worse_half_of_a_large_stage_after_the_first_folds() -> None:
    seqs, labels = _offset_signals(5, seed=0)
    clf = HMMClassifier(seed=0, workers=1, **NARROW).fit(seqs, labels, calibrate=False)
    sel = clf.selection
    assert sel is not None and sel.n_folds == 5
    complete = [t for t in sel.trials if len(t.folds) == sel.n_folds]
    raced = [t for t in sel.trials if t.stage.endswith("raced out")]
    assert raced and all(len(t.folds) == 2 for t in raced)  # the structure stage has 6 candidates
    assert len(complete) + len(raced) == len(sel.trials)
    assert sel.config == complete[0].config and sel.cv_accuracy == max(t.accuracy for t in complete)
    assert all(t.config not in [c.config for c in complete] for t in raced)
