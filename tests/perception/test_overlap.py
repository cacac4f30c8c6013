"""perception.overlap: which of two nearly equal poses the data decide for."""

from __future__ import annotations

import numpy as np

from perception.kdtree import KDTree
from perception.overlap import chamfer, decisive


def _plate_with_hole() -> np.ndarray:
    """A 100 x 40 mm plate sampled every mm with a 6 mm hole off its centre: only the hole
    breaks its half-turn symmetry about the vertical axis."""
    x, y = np.meshgrid(np.arange(-50.0, 50.0), np.arange(-20.0, 20.0))
    pts = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1) * 1e-3
    hole = np.linalg.norm(pts[:, :2] - [0.030, 0.008], axis=1) < 0.003
    return pts[~hole]


def test_the_asymmetry_decides_not_the_bulk_fit() -> None:
    src = _plate_with_hole()
    tgt = src.copy()
    true = np.eye(4)
    true[2, 3] = 0.0004  # the right pose, fitted 0.4 mm off the surface everywhere
    flipped = np.diag([-1.0, -1.0, 1.0, 1.0])  # the half turn, fitted exactly, hole misplaced
    trees = KDTree(src), KDTree(tgt)
    tau = 0.002
    # Over all points the bulk's residuals outweigh the hole: a chamfer prefers the half turn.
    assert chamfer(src, tgt, *trees, flipped, tau) < chamfer(src, tgt, *trees, true, tau)
    # Only the points the poses disagree on: the hole decides.
    c_true, c_flip = decisive(src, tgt, *trees, [true, flipped], tau)
    assert c_true < c_flip


def test_poses_that_agree_everywhere_cost_nothing() -> None:
    src = _plate_with_hole()
    trees = KDTree(src), KDTree(src)
    a, b = np.eye(4), np.eye(4)
    b[2, 3] = 0.0001  # a tenth of a millimetre: no point's residual changes by half of tau
    assert decisive(src, src, *trees, [a, b], 0.002) == [0.0, 0.0]
