"""The simulated kinesthetic teacher: demo shapes, determinism, physically sensible motions."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from domains.errors import InputError
from perception.sim.teacher import MOTIONS, TeachGeometry, teach

PAPER_ACTIONS = ("inserting", "hammering", "wrenching", "aligning", "screwing")


@pytest.mark.parametrize("action", sorted(MOTIONS))
def test_demos_are_t8_with_unit_quaternions_and_distinct_starts(action: str) -> None:
    demos = teach(action, n_demos=6, seed=1)
    assert len(demos) == 6
    for d in demos:
        assert d.ndim == 2 and d.shape[1] == 8 and d.shape[0] > 50
        assert np.all(np.diff(d[:, 0]) > 0) and d[0, 0] == 0.0
        assert np.allclose(np.linalg.norm(d[:, 4:], axis=1), 1.0)
        assert np.all(np.isfinite(d))
    starts = np.array([d[0, 1:4] for d in demos])
    assert np.min(np.linalg.norm(starts[:, None] - starts[None], axis=2) + np.eye(6)) > 0.005
    assert np.std([d[-1, 0] for d in demos]) > 0.05  # each person has their own tempo


def test_paper_actions_are_all_available() -> None:
    assert set(PAPER_ACTIONS) <= set(MOTIONS)


def test_same_seed_same_demos_and_other_seed_differs() -> None:
    a, b, c = teach("hammering", seed=4), teach("hammering", seed=4), teach("hammering", seed=5)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.allclose(a[0][0], c[0][0])


def test_hammering_ends_on_the_bolt_head_top_from_any_direction() -> None:
    g = TeachGeometry(bolt_head_top=0.042)
    demos = teach("hammering", n_demos=8, seed=0, geometry=g)
    ends = np.array([d[-1, 1:4] for d in demos])
    assert np.allclose(ends, [0.0, 0.0, 0.042], atol=0.003)
    # the tool comes from above: the TCP z axis points down at the strike
    z_axes = Rotation.from_quat(np.array([d[-1, [5, 6, 7, 4]] for d in demos])).as_matrix()[:, :, 2]
    assert np.all(z_axes[:, 2] < -0.95)
    # directions about the bolt axis differ between demos (loose rotation)
    yaws = Rotation.from_quat(np.array([d[-1, [5, 6, 7, 4]] for d in demos])).as_euler("xyz")[:, 2]
    assert np.ptp(np.unwrap(yaws)) > np.deg2rad(30)
    # every demo is above the head before the strike
    for d in demos:
        assert d[:, 3].min() > 0.042 - 0.003


def test_wrenching_turns_30_degrees_about_the_bolt_axis() -> None:
    for d in teach("wrenching", n_demos=4, seed=2):
        r = Rotation.from_quat(d[:, [5, 6, 7, 4]])
        start = np.searchsorted(d[:, 0] / d[-1, 0], 0.47)  # in contact from phase ~0.45 (with warp)
        turn = (r[-1] * r[start].inv()).as_rotvec()
        assert abs(np.rad2deg(np.linalg.norm(turn)) - 30.0) < 4.0
        assert abs(turn[2]) / np.linalg.norm(turn) > 0.98
        assert np.ptp(d[start:, 1:4], axis=0).max() < 0.003


def test_screwing_makes_a_half_turn_in_the_slot() -> None:
    g = TeachGeometry.from_catalogue()
    for d in teach("screwing", n_demos=3, seed=3, geometry=g):
        r = Rotation.from_quat(d[:, [5, 6, 7, 4]])
        yaw = np.unwrap(r.as_euler("xyz")[:, 2])
        in_slot = np.abs(d[:, 3] - g.screw_head_top) < 0.004  # tip in the slot
        assert abs(np.ptp(yaw[in_slot]) - np.pi) < np.deg2rad(6)
        assert abs(d[-1, 3] - (g.screw_head_top - g.screw_slot_depth)) < 0.002


@pytest.mark.parametrize("action", ["inserting", "aligning"])
def test_placing_comes_down_onto_the_goal_from_above(action: str) -> None:
    for d in teach(action, n_demos=4, seed=0):
        assert np.linalg.norm(d[-1, 1:4]) < 0.003
        k = np.searchsorted(d[:, 0] / d[-1, 0], 0.5)
        assert np.all(np.linalg.norm(d[k:, 1:3], axis=1) < 0.004)  # straight down over the hole
        z = np.convolve(d[k:, 3], np.ones(9) / 9, mode="valid")  # beyond the tracker noise
        assert np.all(np.diff(z) < 5e-4) and z[0] - z[-1] > 0.005


def test_gripper_offset_is_applied() -> None:
    off = np.eye(4)
    off[2, 3] = -0.1  # gripper 10 cm behind the TCP along its (downward) z axis
    a = teach("drilling", n_demos=2, seed=0)
    b = teach("drilling", n_demos=2, seed=0, T_tcp_gripper=off)
    assert np.allclose(b[0][-1, 3] - a[0][-1, 3], 0.1, atol=1e-3)


@pytest.mark.parametrize(
    "kwargs, match",
    [({"action": "juggling"}, "unknown action 'juggling'; known: aligning"), ({"action": "sawing", "n_demos": 0}, "n_demos")],
)
def test_rejects_bad_requests(kwargs, match) -> None:
    action = kwargs.pop("action")
    with pytest.raises(InputError, match=match):
        teach(action, **kwargs)
