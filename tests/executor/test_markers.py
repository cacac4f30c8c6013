"""Marker tracking: noisy like the paper's AR markers, never exact, lost when facing away."""

from __future__ import annotations

import numpy as np
import pytest

from domains.se3 import rot_x_T, trans
from executor.sim.geometry import Solid
from executor.sim.markers import MarkerNoise, MarkerTracker, PerceptionLost
from executor.sim.objects import ObjectModel
from executor.sim.world import World


def _world(T):
    block = ObjectModel(
        "block",
        "part",
        (Solid("box", (0.02, 0.02, 0.02), trans(0, 0, 0.02)),),
        0.1,
        markers=(trans(0, 0, 0.04),),
    )
    return World({"block": block}, {"block": T}, fixed=("block",))


def test_observations_scatter_with_the_configured_noise():
    w = _world(trans(0.5, 0.0, 0.0))
    noise = MarkerNoise(
        sigma_pos=0.0015, sigma_rot=np.deg2rad(1.5), bias_share=0.5, frames=1, looks=1
    )
    tr = MarkerTracker(w, np.random.default_rng(0), noise)
    true = (w.pose("block") @ trans(0, 0, 0.04))[:3, 3]
    errs = np.array([tr.observe_marker("block")[0][:3, 3] - true for _ in range(400)])
    std = errs.std(axis=0)
    assert np.all(np.abs(std - 0.0015) < 0.0003)
    assert np.abs(errs.mean(axis=0)).max() < 0.0003


def test_averaging_looks_reduces_the_error():
    w = _world(trans(0.5, 0.0, 0.0))
    one = MarkerTracker(w, np.random.default_rng(1), MarkerNoise(looks=1, frames=1))
    many = MarkerTracker(w, np.random.default_rng(1), MarkerNoise(looks=5, frames=10))
    e1 = np.std([one.observe("block")[0, 3] for _ in range(200)])
    e5 = np.std([many.observe("block")[0, 3] for _ in range(200)])
    assert e5 < 0.6 * e1


def test_same_seed_same_observations():
    w = _world(trans(0.5, 0.0, 0.0))
    a = MarkerTracker(w, np.random.default_rng(7)).observe("block")
    b = MarkerTracker(w, np.random.default_rng(7)).observe("block")
    assert np.array_equal(a, b)


def test_rejects_a_marker_facing_away_from_the_camera():
    w = _world(trans(0.5, 0.0, 0.1) @ rot_x_T(np.pi))  # upside down: the marker looks at the floor
    with pytest.raises(PerceptionLost):
        MarkerTracker(w, np.random.default_rng(0)).observe("block")
