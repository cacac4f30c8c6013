"""The simulated demonstrator: shapes, determinism, kinematics, segments, subject styles."""

from __future__ import annotations

import numpy as np
import pytest

from domains.errors import InputError
from perception.sim.human import (
    ACTION_TOOL,
    ACTIONS,
    arm_fk,
    arm_ik,
    simulate_action,
    simulate_session,
    simulate_task_sequences,
    subject_style,
)
from perception.skeleton import PAPER_CHANNELS


def test_ik_inverts_fk_over_the_workspace() -> None:
    rng = np.random.default_rng(0)
    q = np.stack([rng.uniform(-0.8, 0.8, 50), rng.uniform(-0.6, 0.6, 50), rng.uniform(0.2, 2.2, 50)], 1)
    hand = arm_fk(q)
    np.testing.assert_allclose(arm_fk(arm_ik(hand)), hand, atol=1e-9)


def test_action_is_deterministic_per_seed_and_varies_across_seeds() -> None:
    a = simulate_action("sawing", subject=1, seed=3)
    b = simulate_action("sawing", subject=1, seed=3)
    c = simulate_action("sawing", subject=1, seed=4)
    assert a.shape[1] == 4 and a.shape[0] >= 20
    np.testing.assert_array_equal(a, b)
    assert a.shape != c.shape or not np.allclose(a, c)


def test_session_has_segments_with_idle_between() -> None:
    s = simulate_session(["hammering", "inserting", "screwing"], subject=2, seed=1)
    assert s.names == PAPER_CHANNELS
    assert s.angles.shape == (s.t.shape[0], 4)
    assert [seg[2] for seg in s.segments] == ["hammering", "inserting", "screwing"]
    assert s.segments[0][0] > 0
    for (_, e0, _), (s1, _, _) in zip(s.segments, s.segments[1:], strict=False):
        assert s1 - e0 >= 20  # retreat + idle + approach, >= 1 s at 20 Hz
    assert s.stream.angles.shape == s.angles.shape
    np.testing.assert_allclose(np.diff(s.t), 0.05)


def test_subjects_differ_in_style() -> None:
    styles = [subject_style(i) for i in range(5)]
    assert len({round(st.amplitude, 6) for st in styles}) == 5
    assert len({round(st.tempo, 6) for st in styles}) == 5


def test_tracker_noise_is_several_degrees() -> None:
    x = simulate_action("drilling", subject=0, seed=0)
    jitter = np.rad2deg(np.std(np.diff(x, axis=0), axis=0) / np.sqrt(2))
    assert np.all(jitter > 1.5) and np.all(jitter < 15)


def test_alike_actions_are_closer_than_different_ones() -> None:
    def mean_std(a: str) -> np.ndarray:
        xs = [simulate_action(a, subject=0, seed=s) for s in range(4)]
        return np.concatenate([np.mean([x.mean(0) for x in xs], 0), np.mean([x.std(0) for x in xs], 0)])

    saw, rasp, hammer = mean_std("sawing"), mean_std("rasping"), mean_std("hammering")
    assert np.linalg.norm(saw - rasp) < np.linalg.norm(saw - hammer)


def test_task_sequences_use_each_actions_tool() -> None:
    tasks = simulate_task_sequences(5, seed=0)
    assert len(tasks) == 5
    for steps in tasks:
        for action, part, tool in steps:
            assert action in ACTIONS and tool == ACTION_TOOL[action] and isinstance(part, str)


def test_rejects_unknown_action_and_bad_rate() -> None:
    with pytest.raises(InputError, match="known: hammering"):
        simulate_action("juggling")
    with pytest.raises(InputError, match="rate"):
        simulate_session(["sawing"], rate_hz=0)
