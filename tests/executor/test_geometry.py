"""Compound geometry: holes become openings between convex geoms."""

from __future__ import annotations

import numpy as np

from domains.se3 import trans
from executor.sim.geometry import RING_SEGMENTS, Solid, decompose


def _covers(geoms, x, y, z):
    for g in geoms:
        p = np.linalg.inv(g.pose) @ np.array([x, y, z, 1.0])
        if g.kind == "box" and np.all(np.abs(p[:3]) <= np.asarray(g.size) + 1e-12):
            return True
        if g.kind == "cylinder" and np.hypot(p[0], p[1]) <= g.size[0] and abs(p[2]) <= g.size[1]:
            return True
    return False


def test_box_with_through_hole_leaves_the_hole_open():
    board = Solid("box", (0.08, 0.03, 0.02))
    hole = Solid("cylinder", (0.005, 0.03), trans(0.04, 0.0, 0.0), subtract=True)
    geoms = decompose([board, hole])
    assert len(geoms) > 1
    assert not _covers(geoms, 0.04, 0.0, 0.0)  # the hole axis is free
    assert _covers(geoms, 0.04, 0.012, 0.0)  # beside the hole is solid
    assert _covers(geoms, -0.05, 0.0, 0.01)


def test_blind_hole_keeps_a_floor():
    board = Solid("box", (0.05, 0.05, 0.02))
    hole = Solid("cylinder", (0.004, 0.01), trans(0.0, 0.0, 0.01), subtract=True)  # top half only
    geoms = decompose([board, hole])
    assert not _covers(geoms, 0.0, 0.0, 0.015)
    assert _covers(geoms, 0.0, 0.0, -0.015)


def test_cylinder_with_coaxial_bore_becomes_a_ring():
    nut = Solid("cylinder", (0.012, 0.006))
    bore = Solid("cylinder", (0.005, 0.007), subtract=True)
    geoms = decompose([nut, bore])
    assert len(geoms) == RING_SEGMENTS
    assert not _covers(geoms, 0.0, 0.0, 0.0)
    assert _covers(geoms, 0.009, 0.0, 0.0)
