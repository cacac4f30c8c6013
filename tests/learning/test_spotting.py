"""Spotting on a continuous stream: segments, no-action spans, smoothing."""

from __future__ import annotations

import numpy as np
import pytest

from domains.errors import InputError
from learning.actions import ActionRecognizer, HMMClassifier, Segment
from learning.actions.spotting import segment_vote, smooth_runs


def _hmm() -> HMMClassifier:
    rng = np.random.default_rng(0)
    seqs, labels = [], []
    for _ in range(6):
        for label, f in (("fast", 2.0), ("slow", 0.4)):
            t = np.arange(60) / 20
            seqs.append(np.stack([np.sin(2 * np.pi * f * t + rng.uniform(0, 6)), np.cos(2 * np.pi * f * t)], 1)
                        + rng.normal(0, 0.1, (60, 2)))
            labels.append(label)
    return HMMClassifier(n_states=3, n_symbols=8, emission="discrete", topology="left-right", features="raw",
                         covariance="diag", standardise="global", resample=0, paths=1, n_restarts=1, n_iter=15).fit(seqs, labels)


def test_spots_actions_and_no_action_in_a_stream() -> None:
    rec = ActionRecognizer(_hmm(), None)
    rng = np.random.default_rng(1)
    t = np.arange(80) / 20
    fast = np.stack([np.sin(2 * np.pi * 2.0 * t), np.cos(2 * np.pi * 2.0 * t)], 1)
    idle = np.full((60, 2), 8.0)  # far from anything trained on
    slow = np.stack([np.sin(2 * np.pi * 0.4 * t), np.cos(2 * np.pi * 0.4 * t)], 1)
    stream = np.concatenate([fast, idle, slow]) + rng.normal(0, 0.1, (220, 2))
    segs = rec.spot(stream)
    assert all(isinstance(s, Segment) for s in segs)
    assert segs[0].start == 0 and segs[-1].end == 220
    assert all(a.end == b.start for a, b in zip(segs, segs[1:], strict=False))
    labels = [s.action for s in segs]
    assert labels[0] == "fast" and labels[-1] == "slow" and None in labels
    idle_seg = next(s for s in segs if s.action is None)
    assert 70 <= idle_seg.start <= 95 and 125 <= idle_seg.end <= 150
    assert all(0.0 <= s.posterior <= 1.0 for s in segs)


def test_smoothing_absorbs_short_runs() -> None:
    labels = np.array([0] * 20 + [1] * 3 + [0] * 20 + [2] * 15)
    runs = smooth_runs(labels, 10)
    assert [r[0] for r in runs] == [0, 2] and runs[0][1:] == [0, 43]


def test_vote_reports_missed_when_most_frames_are_no_action() -> None:
    dec = np.array([-1] * 30 + [2] * 10)
    assert segment_vote(dec, 0, 40, 54, 15) == -1
    dec = np.array([-1] * 10 + [2] * 20 + [1] * 10)
    assert segment_vote(dec, 0, 40, 54, 15) == 2


def test_rejects_streams_shorter_than_the_window() -> None:
    rec = ActionRecognizer(_hmm(), None)
    with pytest.raises(InputError, match="too short"):
        rec.spot(np.zeros((10, 2)))
    with pytest.raises(InputError, match="NaN"):
        rec.spot(np.full((30, 2), np.nan))


def test_rest_between_simulated_actions_is_found_and_no_action_frame_is_rest() -> None:
    from learning.actions.spotting import _runs, rest_frames
    from perception.sim.human import simulate_session

    for seed, subject in ((0, 0), (1, 2)):
        s = simulate_session(["inserting", "hammering", "aligning"], subject=subject, seed=seed)
        rest = rest_frames(s.angles, 20.0)
        for a, b, _ in s.segments:
            assert not rest[a:b].any()
        assert rest[: s.segments[0][0] - 25].all()  # the idle start, before the approach
        moving = [r for r in _runs(rest.astype(int)) if r[0] == 0]
        assert len(moving) == 3


def test_no_rest_when_the_stream_neither_starts_nor_ends_still() -> None:
    from learning.actions.spotting import rest_frames

    rng = np.random.default_rng(2)
    t = np.arange(200) / 20
    moving = np.stack([np.sin(2 * np.pi * 1.5 * t), np.cos(2 * np.pi * 0.7 * t)], 1)
    parked = np.concatenate([moving[:60], np.full((80, 2), 3.0), moving[60:120]]) + rng.normal(0, 0.05, (200, 2))
    assert not rest_frames(parked, 20.0).any()


def test_soft_vote_weighs_sure_frames_above_hesitant_ones() -> None:
    dec = np.array([1] * 22 + [2] * 18)
    post = np.zeros((40, 3))
    post[:22] = [0.25, 0.4, 0.35]  # the majority label, decided by a narrow margin
    post[22:] = [0.0, 0.05, 0.95]
    assert segment_vote(dec, 0, 54, 54, 15) == 1  # hard majority
    assert segment_vote(dec, 0, 54, 54, 15, posteriors=post) == 2


def test_alignment_moves_the_streams_rest_posture_onto_the_trainers() -> None:
    from learning.actions.spotting import rest_posture

    rng = np.random.default_rng(3)
    t = np.arange(80) / 20
    act = np.stack([np.sin(2 * np.pi * 2.0 * t), np.cos(2 * np.pi * 2.0 * t)], 1) + 3.0
    rest = np.zeros((40, 2))
    stream = np.concatenate([rest, act, rest]) + rng.normal(0, 0.02, (160, 2))
    base = rest_posture(stream)
    assert base is not None and np.allclose(base, 0.0, atol=0.05)
    hmm = _hmm()
    rec = ActionRecognizer(hmm, None, rest_posture=base)
    shifted = stream + np.array([0.7, -0.4])  # another person holds the arm differently
    assert np.allclose(rec.align(shifted), stream, atol=0.05)
    assert np.array_equal(ActionRecognizer(hmm, None).align(shifted), shifted)  # no reference: unchanged
    with pytest.raises(InputError, match="rest posture"):
        ActionRecognizer(hmm, None, rest_posture=[0.0, 0.0, 0.0])
