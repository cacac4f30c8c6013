"""The Bayesian object/action model (Eq. 8-13): priors, back-off, evidence, posterior."""

from __future__ import annotations

import numpy as np
import pytest

from domains.errors import InputError
from learning.actions import ActionPriors, ActionRecognizer, HMMClassifier
from learning.actions.bayes import NO_TOOL, Confusion
from learning.actions.bayes import UNKNOWN as UNKNOWN_LABEL
from learning.evidence import ConfusionEvidence, confusion_from_accuracy

STEPS = [
    [("hammering", "bolt", "hammer"), ("inserting", "bolt", None), ("screwing", "screw", "screwdriver")],
    [("inserting", "screw", None), ("aligning", "nut", None), ("fixing", "baseboard", "g-clamp")],
    [("hammering", "bolt", "hammer"), ("aligning", "nut", None)],
]


def _priors(**kw) -> ActionPriors:
    return ActionPriors.from_sequences(STEPS, **kw)


def test_counts_and_normalises_action_given_part_and_tool() -> None:
    p = _priors()
    for part in p.parts:
        for tool in p.tools:
            assert sum(p.p_action(part, tool).values()) == pytest.approx(1.0)
    d = p.p_action("bolt", "hammer")
    assert max(d, key=d.get) == "hammering"
    d = p.p_action("nut", None)
    assert max(d, key=d.get) == "aligning"


def test_unseen_pair_backs_off_to_the_tool_first() -> None:
    p = _priors()
    d = p.p_action("nut", "hammer")  # never seen together: the hammer decides
    assert max(d, key=d.get) == "hammering"
    d = p.p_action("screw", None)  # by hand on a screw: the part decides among hand actions
    assert max(d, key=d.get) == "inserting"


def test_object_prior_marginalises_over_recogniser_uncertainty() -> None:
    p = _priors()
    sure = p.object_prior({"bolt": 1.0}, {"hammer": 1.0})
    unsure = p.object_prior({"bolt": 1.0}, {"hammer": 0.5, "screwdriver": 0.5})
    h, s = p.actions.index("hammering"), p.actions.index("screwing")
    assert sure[h] > unsure[h] and unsure[s] > sure[s]
    assert sure.sum() == pytest.approx(1.0) and unsure.sum() == pytest.approx(1.0)


def test_confusion_gives_probability_of_truth_given_decision() -> None:
    c = Confusion.from_pairs([("saw", "saw")] * 8 + [("wood-planer", "saw")] * 2 + [("wood-planer", "wood-planer")] * 10,
                             ["saw", "wood-planer", NO_TOOL])
    g = c.given_decision("saw", alpha=0.0)
    assert g["saw"] == pytest.approx(0.8) and g["wood-planer"] == pytest.approx(0.2)
    assert c.accuracy()["wood-planer"] == pytest.approx(10 / 12)


def test_rejects_unknown_labels() -> None:
    p = _priors()
    with pytest.raises(InputError, match="unknown part 'plate'; known"):
        p.p_action("plate", None)
    with pytest.raises(InputError, match="unknown tool 'spoon'"):
        p.object_prior(None, {"spoon": 1.0})
    with pytest.raises(InputError, match="unknown action"):
        ActionPriors.from_sequences([[("juggling", "bolt", None)]], actions=["hammering"])
    with pytest.raises(InputError, match="no training steps"):
        ActionPriors.from_sequences([])


def _toy_hmm() -> HMMClassifier:
    rng = np.random.default_rng(0)
    seqs, labels = [], []
    for _ in range(6):
        for label, f in (("hammering", 2.0), ("screwing", 2.2), ("aligning", 0.3)):
            t = np.arange(40) / 20
            seqs.append(np.stack([np.sin(2 * np.pi * f * t + rng.uniform(0, 6))] * 2, 1) + rng.normal(0, 0.3, (40, 2)))
            labels.append(label)
    return HMMClassifier(n_states=3, n_symbols=8, emission="gaussian", topology="left-right", features="raw",
                         covariance="diag", standardise="global", resample=0, paths=1, n_restarts=1, n_iter=10).fit(seqs, labels)


def test_tool_evidence_decides_between_actions_that_move_alike() -> None:
    hmm = _toy_hmm()
    priors = ActionPriors.from_sequences(
        [[("hammering", "bolt", "hammer"), ("screwing", "screw", "screwdriver"), ("aligning", "nut", None)]] * 5
    )
    rec = ActionRecognizer(hmm, priors)
    t = np.arange(15) / 20
    window = np.stack([np.sin(2 * np.pi * 2.1 * t)] * 2, 1)  # between the two fast sines
    with_hammer = rec.posterior(window, {"bolt": 1.0}, {"hammer": 1.0})
    with_driver = rec.posterior(window, {"screw": 1.0}, {"screwdriver": 1.0})
    assert max(with_hammer, key=with_hammer.get) == "hammering"
    assert max(with_driver, key=with_driver.get) == "screwing"
    assert sum(with_hammer.values()) == pytest.approx(1.0)


def test_without_priors_posterior_follows_the_hmm() -> None:
    hmm = _toy_hmm()
    rec = ActionRecognizer(hmm, None)
    t = np.arange(15) / 20
    window = np.stack([np.sin(2 * np.pi * 0.3 * t)] * 2, 1)
    post = rec.posterior(window)
    ll = hmm.log_likelihoods(window)
    assert max(post, key=post.get) == max(ll, key=ll.get)


def test_confusion_evidence_is_seeded_and_follows_the_rows() -> None:
    tool = confusion_from_accuracy({"saw": 0.9, "wood-planer": 0.9}, similar={"saw": ["wood-planer"]})
    part = confusion_from_accuracy({"baseboard": 1.0}, none_label=False)
    ev = ConfusionEvidence(part, tool)
    decisions = [ev.decide("saw", "tool", s) for s in range(400)]
    assert decisions == [ev.decide("saw", "tool", s) for s in range(400)]
    assert 0.85 < np.mean([d == "saw" for d in decisions]) < 0.95
    assert ev.decide(None, "tool", 0) is None
    with pytest.raises(InputError, match="unknown evidence kind"):
        ev.decide("saw", "colour", 0)


def test_evidence_weighs_confusion_rows_by_how_often_objects_occur() -> None:
    tool = Confusion.from_pairs(
        [("hammer", "hammer")] * 9 + [("hammer", None)] + [("screwdriver", "screwdriver")] * 10 + [(None, None)] * 10,
        ["hammer", "screwdriver", NO_TOOL],
    )
    part = Confusion.from_pairs([(p, p) for p in ("bolt", "nut", "screw", "baseboard")] * 5,
                                ["bolt", "nut", "screw", "baseboard", NO_TOOL])
    p = _priors(part_confusion=part, tool_confusion=tool)
    parts, tools = p.evidence("bolt", None)
    assert max(parts, key=parts.get) == "bolt"
    # Nothing recognised in the hand: most likely the bare hand, a missed hammer possible.
    assert max(tools, key=tools.get) == NO_TOOL and tools["hammer"] > tools["screwdriver"]
    assert sum(tools.values()) == pytest.approx(1.0)


def test_a_missed_tool_points_to_the_tools_the_recogniser_misses_not_the_bare_hand() -> None:
    from learning.actions.bayes import UNKNOWN

    labels = ["hammer", "screwdriver", "g-clamp", NO_TOOL, UNKNOWN]
    pairs = ([("hammer", "hammer")] * 12 + [("hammer", UNKNOWN)] * 8 + [("screwdriver", "screwdriver")] * 20
             + [("g-clamp", "g-clamp")] * 20 + [(None, None)] * 20)
    conf = Confusion.from_pairs(pairs, labels)
    part = Confusion.from_pairs([(p, p) for p in ("bolt", "nut", "screw", "baseboard") for _ in range(5)],
                                ["baseboard", "bolt", "nut", "screw", NO_TOOL, UNKNOWN])
    p = _priors(part_confusion=part, tool_confusion=conf)
    _, missed = p.evidence("bolt", UNKNOWN)
    _, bare = p.evidence("bolt", None)
    assert max(missed, key=missed.get) == "hammer" and missed[NO_TOOL] < 0.1
    assert bare[NO_TOOL] > 0.9 and bare["hammer"] < 0.05
    prior = p.object_prior(*p.evidence("bolt", UNKNOWN))
    assert p.actions[int(np.argmax(prior))] == "hammering"
    # An unknown part spreads over the parts like no part evidence at all.
    assert np.allclose(p.object_prior({UNKNOWN: 1.0}, None), p.object_prior(None, None))


def test_confusion_rows_are_smoothed_by_one_pseudo_count_per_row_by_default() -> None:
    c = Confusion.from_pairs([("saw", "saw")] * 10, ["saw", "wood-planer", NO_TOOL, UNKNOWN_LABEL])
    like = c.likelihood("saw")
    assert like["saw"] == pytest.approx(10.25 / 11) and like["wood-planer"] == pytest.approx(0.25)


def test_smoothing_is_chosen_by_how_well_it_predicts_held_out_tasks() -> None:
    from learning.actions.bayes import select_alpha

    # Actions follow from their objects: little smoothing predicts best.
    tidy = [[("hammering", "bolt", "hammer"), ("inserting", "bolt", None)] for _ in range(6)]
    assert select_alpha(tidy) <= 0.03
    # The same objects lead to different actions: a larger pseudo-count is safer.
    messy = [[("hammering", "bolt", None), ("inserting", "bolt", None)], [("aligning", "bolt", None)],
             [("wrenching", "bolt", None), ("hammering", "bolt", None)], [("inserting", "nut", None)]]
    assert select_alpha(messy) > select_alpha(tidy)
    with pytest.raises(InputError, match="at least two"):
        select_alpha(tidy[:1])
