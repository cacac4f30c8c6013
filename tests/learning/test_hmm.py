"""HMMClassifier on generic (non-skeleton) signals: training, scoring, persistence, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from domains.errors import InputError
from learning.actions import HMMClassifier
from learning.actions.forward import sequence_loglik, sequence_logliks, window_logliks
from learning.actions.hmm import ModelFileError


def _signals(n: int, seed: int, k: int = 2, phase: bool = True) -> tuple[list[np.ndarray], list[str]]:
    """Three labels of k-channel signals: slow sine, fast sine, a ramp; random lengths.

    With `phase`, each sine starts at a random phase (no fixed order of events).
    """
    rng = np.random.default_rng(seed)
    seqs, labels = [], []
    for _ in range(n):
        for label, f in (("slow", 0.5), ("fast", 2.0), ("ramp", 0.0)):
            T = int(rng.integers(30, 60))
            t = np.arange(T) / 20.0
            ph = rng.uniform(0, 6) if phase else 0.0
            base = np.sin(2 * np.pi * f * t + ph) if f else np.linspace(-1, 1, T)
            x = np.stack([base * (j + 1) for j in range(k)], 1) + rng.normal(0, 0.15, (T, k))
            seqs.append(x)
            labels.append(label)
    return seqs, labels


FAST = {"n_restarts": 1, "n_iter": 10}
#: Every setting given, so nothing is chosen by cross-validation (the auto mode has its own tests).
FULL = {"n_states": 3, "n_symbols": 8, "emission": "gaussian", "topology": "ergodic", "features": "raw",
        "covariance": "diag", "standardise": "global", "resample": 0, "paths": 1}


def fixed(**kw: object) -> HMMClassifier:
    """A classifier with every setting given (FULL overridden by kw) and fast EM."""
    return HMMClassifier(**{**FULL, **FAST, **kw})  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "kw",
    [
        {"emission": "discrete", "topology": "ergodic", "features": "raw", "n_states": 4},
        {"emission": "gaussian", "topology": "left-right", "features": "raw", "n_states": 5},
        {"emission": "gaussian", "topology": "ergodic", "features": "velocity", "n_states": 3},
        {"emission": "gaussian", "topology": "left-right", "features": "both", "n_states": 4, "covariance": "full"},
        {"emission": "gaussian", "topology": "left-right", "features": "raw", "n_states": 4, "covariance": "tied",
         "standardise": "sequence", "resample": 20},
    ],
)
def test_classifies_held_out_signals(kw: dict) -> None:
    phase = kw["topology"] == "ergodic"  # a left-right model wants events in a fixed order
    seqs, labels = _signals(6, seed=0, k=3, phase=phase)
    clf = fixed(**kw).fit(seqs, labels, calibrate=False)
    test, truth = _signals(4, seed=1, k=3, phase=phase)
    pred = clf.predict(test)
    assert np.mean([p == y for p, y in zip(pred, truth, strict=True)]) >= 0.75  # chance is 0.33
    assert set(clf.log_likelihoods(test[0])) == {"slow", "fast", "ramp"}
    assert clf.selection is None and not clf.auto  # every setting given: nothing chosen


def test_paper_configuration() -> None:
    clf = HMMClassifier.paper(seed=3)
    assert (clf.n_states, clf.n_symbols, clf.emission, clf.topology, clf.features) == (
        10, 8, "discrete", "ergodic", "raw")
    assert clf.seed == 3 and not clf.auto


def test_left_right_model_never_moves_backwards() -> None:
    seqs, labels = _signals(4, seed=0)
    clf = fixed(n_states=4, topology="left-right").fit(seqs, labels, calibrate=False)
    for m in clf.models.values():
        assert np.allclose(np.tril(m.transmat, -1), 0.0)
        assert m.startprob[0] == pytest.approx(1.0)


def test_unseen_symbol_gives_finite_likelihood() -> None:
    seqs, labels = _signals(4, seed=0)
    clf = fixed(emission="discrete").fit(seqs, labels, calibrate=False)
    far = np.full((20, 2), 1e3)  # nowhere near any training frame
    ll = clf.log_likelihoods(far)
    assert all(np.isfinite(v) for v in ll.values())
    for m in clf.models.values():
        assert np.all(m.emission > 0)


@pytest.mark.parametrize("covariance", ["diag", "full"])
def test_forward_matches_hmmlearn_score(covariance: str) -> None:
    from hmmlearn.hmm import GaussianHMM

    seqs, labels = _signals(3, seed=0)
    clf = fixed(covariance=covariance).fit(seqs, labels, calibrate=False)
    m = clf.models["slow"]
    ref = GaussianHMM(n_components=3, covariance_type=covariance)
    ref.startprob_, ref.transmat_, ref.means_, ref.covars_ = m.startprob, m.transmat, m.means, m.covars
    z = (seqs[0] - clf.mean) / clf.scale
    assert clf.log_likelihoods(seqs[0])["slow"] == pytest.approx(ref.score(z), rel=1e-9, abs=1e-6)


def test_batched_scores_equal_scoring_each_sequence_alone() -> None:
    rng = np.random.default_rng(0)
    start = np.array([0.5, 0.3, 0.2])
    trans = rng.dirichlet(np.ones(3), size=3)
    log_bs = [rng.normal(-2, 1, (int(n), 3)) for n in rng.integers(1, 50, size=9)]
    batched = sequence_logliks(log_bs, start, trans)
    for b, v in zip(log_bs, batched, strict=True):
        assert v == pytest.approx(sequence_loglik(b, start, trans), rel=1e-12)


def test_window_scores_equal_scoring_each_window_alone() -> None:
    rng = np.random.default_rng(0)
    log_b = rng.normal(-2, 1, (40, 3))
    start = np.array([0.5, 0.3, 0.2])
    trans = rng.dirichlet(np.ones(3), size=3)
    w = window_logliks(log_b, start, trans, 15)
    assert w.shape == (26,)
    for i in (0, 7, 25):
        assert w[i] == pytest.approx(window_logliks(log_b[i : i + 15], start, trans, 15)[0])


@pytest.mark.parametrize("kw", [{"emission": "discrete"}, {"emission": "gaussian"},
                                {"emission": "gaussian", "covariance": "full", "features": "both"}])
def test_save_load_round_trip_gives_identical_likelihoods(tmp_path: Path, kw: dict) -> None:
    seqs, labels = _signals(4, seed=0)
    clf = fixed(**kw).fit(seqs, labels)
    clf.save(tmp_path / "m")
    assert json.loads((tmp_path / "m" / "model.json").read_text())["format"] == "pad.hmm-classifier/2"
    back = HMMClassifier.load(tmp_path / "m")
    assert back.config() == clf.config() and back.temperature == clf.temperature
    assert back.log_likelihoods(seqs[1]) == clf.log_likelihoods(seqs[1])
    assert back.thresholds == clf.thresholds
    np.testing.assert_array_equal(back.window_log_likelihoods(seqs[1]), clf.window_log_likelihoods(seqs[1]))


def test_reads_format_1_models(tmp_path: Path) -> None:
    """A /1 folder (diagonal Gaussians as m<i>_variances, five settings) loads and scores alike."""
    seqs, labels = _signals(4, seed=0)
    clf = fixed(topology="left-right").fit(seqs, labels, calibrate=False)
    clf.save(tmp_path / "m")
    meta = json.loads((tmp_path / "m" / "model.json").read_text())
    meta["format"] = "pad.hmm-classifier/1"
    meta["config"] = {k: meta["config"][k] for k in
                      ("n_states", "n_symbols", "emission", "topology", "features", "seed", "n_restarts", "n_iter")}
    del meta["selection"], meta["factor"]
    (tmp_path / "m" / "model.json").write_text(json.dumps(meta))
    with np.load(tmp_path / "m" / "arrays.npz") as npz:
        arrays = {k.replace("_covars", "_variances"): npz[k] for k in npz.files}
    np.savez(tmp_path / "m" / "arrays.npz", **arrays)
    back = HMMClassifier.load(tmp_path / "m")
    assert (back.covariance, back.standardise, back.resample) == ("diag", "global", 0)
    assert back.log_likelihoods(seqs[2]) == clf.log_likelihoods(seqs[2])


def test_load_refuses_pickles_and_bad_shapes(tmp_path: Path) -> None:
    seqs, labels = _signals(3, seed=0)
    clf = fixed(emission="discrete").fit(seqs, labels, calibrate=False)
    clf.save(tmp_path / "m")
    with np.load(tmp_path / "m" / "arrays.npz") as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays["m0_transmat"] = arrays["m0_transmat"][:2]
    np.savez(tmp_path / "m" / "arrays.npz", **arrays)
    with pytest.raises(ModelFileError, match="m0_transmat"):
        HMMClassifier.load(tmp_path / "m")
    arrays["m0_transmat"] = np.array([object()] * 9, dtype=object)
    np.savez(tmp_path / "m" / "arrays.npz", **arrays)
    with pytest.raises(ModelFileError):
        HMMClassifier.load(tmp_path / "m")
    meta = json.loads((tmp_path / "m" / "model.json").read_text())
    meta["format"] = "pickle"
    (tmp_path / "m" / "model.json").write_text(json.dumps(meta))
    with pytest.raises(ModelFileError, match="format"):
        HMMClassifier.load(tmp_path / "m")
    with pytest.raises(ModelFileError, match="no model.json"):
        HMMClassifier.load(tmp_path / "nothing")


def test_rejects_bad_training_input() -> None:
    seqs, labels = _signals(2, seed=0)
    with pytest.raises(InputError, match="mismatched lengths"):
        fixed().fit(seqs, labels[:-1])
    with pytest.raises(InputError, match="empty"):
        fixed().fit([np.zeros((0, 2))], ["a"])
    with pytest.raises(InputError, match="NaN"):
        fixed().fit([np.full((5, 2), np.nan)], ["a"])
    with pytest.raises(InputError, match="different numbers of channels"):
        fixed().fit([np.zeros((5, 2)), np.zeros((5, 3))], ["a", "b"])
    with pytest.raises(InputError, match="known: discrete, gaussian"):
        HMMClassifier(emission="poisson")
    with pytest.raises(InputError, match="known: ergodic, left-right"):
        HMMClassifier(topology="circle")
    with pytest.raises(InputError, match="n_states must be an integer >= 1"):
        HMMClassifier(n_states=0)


def test_rejects_bad_query_input() -> None:
    seqs, labels = _signals(3, seed=0)
    clf = fixed().fit(seqs, labels, calibrate=False)
    with pytest.raises(InputError, match="trained on 2"):
        clf.log_likelihoods(np.zeros((10, 3)))
    with pytest.raises(InputError, match="NaN"):
        clf.predict([np.full((10, 2), np.nan)])
    with pytest.raises(InputError, match="not trained"):
        HMMClassifier().log_likelihoods(np.zeros((10, 2)))
    whole = fixed(standardise="sequence").fit(seqs, labels, calibrate=False)
    with pytest.raises(InputError, match="cannot score sliding windows"):
        whole.window_log_likelihoods(seqs[0])


def _mean_log_posterior(clf: HMMClassifier, beta: float, seqs: list[np.ndarray], labels: list[str]) -> float:
    vals = []
    for x, y in zip(seqs, labels, strict=True):
        s = beta * clf.window_log_likelihoods(x)
        s = s - s.max(axis=1, keepdims=True)
        logp = s - np.log(np.exp(s).sum(axis=1, keepdims=True))
        vals.append(logp[:, clf.labels.index(y)])
    return float(np.concatenate(vals).mean())


def test_calibrated_temperature_beats_the_extremes_on_new_data_and_is_saved(tmp_path: Path) -> None:
    seqs, labels = _signals(4, seed=0)
    clf = fixed().fit(seqs, labels)
    test, truth = _signals(3, seed=5)
    chosen = _mean_log_posterior(clf, clf.temperature, test, truth)
    # The held-out log-probability of the true label is better at the calibrated temperature
    # than at the grid's ends (1e-3: every window a coin toss; 1: overconfident).
    assert chosen > _mean_log_posterior(clf, 1e-3, test, truth)
    assert chosen > _mean_log_posterior(clf, 1.0, test, truth)
    clf.save(tmp_path / "m")
    assert HMMClassifier.load(tmp_path / "m").temperature == clf.temperature
    assert json.loads((tmp_path / "m" / "model.json").read_text())["temperature"] == clf.temperature
