"""A recogniser's templates: each object's views prepared at one keypoint spacing, with what
every hypothesis about them reuses (principal frame, reach from the centroid), and the pose
starts and coverage bounds computed from them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from domains.errors import RecognitionError
from perception.kdtree import KDTree
from perception.registration import Prepared, clean_pcd, occupied_voxels, point_spacing, prepare

#: Fewest keypoints a template view should have: consensus needs distinctive points.
MIN_KEYPOINTS = 120
_VOXEL_STEP = 1.2


@dataclass(frozen=True)
class Frame:
    """A point set's centroid (3,) and principal axes (3, 3) (rows, largest spread first)."""

    centre: np.ndarray
    axes: np.ndarray


def principal_frame(pts: np.ndarray) -> Frame:
    """The principal frame of (N,3) points."""
    c = pts.mean(0)
    _, _, vt = np.linalg.svd(pts - c, full_matrices=False)
    return Frame(c, vt)


def principal_alignments(src: Frame, tgt: Frame) -> list[np.ndarray]:
    """The 4 proper rotations (4x4) putting src's principal axes and centroid onto tgt's."""
    out = []
    for signs in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        d = np.array([signs[0], signs[1], 1.0])
        r = tgt.axes.T @ np.diag(d) @ src.axes
        if np.linalg.det(r) < 0:
            d[2] = -1.0
            r = tgt.axes.T @ np.diag(d) @ src.axes
        t = np.eye(4)
        t[:3, :3] = r
        t[:3, 3] = tgt.centre - r @ src.centre
        out.append(t)
    return out


@dataclass(frozen=True)
class Template:
    """One view of one object, prepared for recognition."""

    name: str
    index: int
    prep: Prepared
    #: Bounding-box diagonal (m).
    extent: float
    #: Mean rgb in [0, 1] (None: no colour).
    colour: np.ndarray | None
    tree: KDTree = field(repr=False)
    #: Principal frame of the half-voxel copy (the pose starts' source).
    frame: Frame = field(repr=False)
    #: Largest distance (m) of a half-voxel copy point from its centroid.
    radius: float = 0.0


def prepare_templates(templates: Mapping[str, Any], descriptor: str) -> list[Template]:
    """Every object's views (object id -> one cloud or a list of clouds) prepared at the
    object's keypoint spacing (`object_voxel`, one per object)."""
    out: list[Template] = []
    for name, clouds in templates.items():
        views = clouds if isinstance(clouds, list | tuple) else [clouds]
        if not views:
            raise RecognitionError(f"object {name!r} has no template")
        pcds = [clean_pcd(cloud, f"template {name!r}[{i}]") for i, cloud in enumerate(views)]
        # One keypoint spacing per object, on a coarse grid: the scene cluster is then
        # prepared once per spacing, not once per template view.
        voxel = _object_voxel([np.asarray(p.points) for p in pcds])
        for i, pcd in enumerate(pcds):
            pts = np.asarray(pcd.points)
            extent = float(np.linalg.norm(pts.max(0) - pts.min(0)))
            prep = prepare(pcd, voxel, descriptor)
            col = np.asarray(pcd.colors).mean(0) if pcd.has_colors() else None
            fine = np.asarray(prep.fine.points)
            frame = principal_frame(fine)
            radius = float(np.linalg.norm(fine - frame.centre, axis=1).max())
            out.append(Template(name, i, prep, extent, col, prep.fine_tree, frame, radius))
    return out


def object_voxel(pts: np.ndarray) -> float:
    """Keypoint spacing (m) for an object: 1/25 of its diagonal, no finer than 1.5x the spacing."""
    diag = float(np.linalg.norm(pts.max(0) - pts.min(0)))
    return max(diag / 25.0, 1.5 * point_spacing(pts), 1e-4)


def _snap(voxel: float) -> float:
    """`voxel` rounded to a power of 1.2 (m): objects of similar size share one."""
    return float(_VOXEL_STEP ** round(math.log(voxel) / math.log(_VOXEL_STEP)))


def _object_voxel(views: list[np.ndarray]) -> float:
    """One keypoint spacing (m) for all of an object's template views (see `object_voxel`).

    Finer (down to 1.5x the point spacing) while a view would keep fewer than MIN_KEYPOINTS:
    a thin or sparsely seen object (a wrench) has too few at 1/25 of its diagonal.
    """
    floor = max(1.5 * point_spacing(v) for v in views)
    voxel = max(_snap(max(object_voxel(v) for v in views)), floor)
    while voxel / _VOXEL_STEP >= floor and min(occupied_voxels(v, voxel) for v in views) < MIN_KEYPOINTS:
        voxel /= _VOXEL_STEP
    return voxel


#: Cells per axis of the largest extent in `CoverageBound`'s grid.
BOUND_CELLS = 48


class CoverageBound:
    """Upper bounds of the share of a cluster's points any placement of a template can explain.

    A template whose points lie within `radius` of its centroid explains (within `tol`) only
    points within radius + tol of wherever that centroid goes: at most the most points any
    ball that large holds. That ball lies in a window of grid cells (its bounding cube's cells),
    so the largest window sum of the points' cell counts bounds it, and a small template (a
    nut) cannot explain most of a board however well it fits a patch of it.
    """

    def __init__(self, pts: np.ndarray) -> None:
        lo = pts.min(0)
        ext = float((pts.max(0) - lo).max())
        self.cell = max(ext / BOUND_CELLS, 1e-6)
        keys = np.floor((pts - lo) / self.cell).astype(np.int64)
        dims = keys.max(0) + 1
        grid = np.zeros(tuple(int(d) for d in dims), dtype=np.int64)
        np.add.at(grid, (keys[:, 0], keys[:, 1], keys[:, 2]), 1)
        # Summed-volume table with a zero border: any box's count from 8 of its entries.
        self.table = np.zeros(tuple(int(d) + 1 for d in dims), dtype=np.int64)
        self.table[1:, 1:, 1:] = grid.cumsum(0).cumsum(1).cumsum(2)
        self.n = len(pts)
        self._by_width: dict[int, float] = {}

    def share(self, reach: float) -> float:
        """Largest share of the points inside any ball of radius `reach` (m), bounded above."""
        w = int(math.floor(2.0 * reach / self.cell)) + 2  # cells a ball's bounding cube can touch
        if w not in self._by_width:
            s = self.table
            a, b, c = (min(w, d - 1) for d in s.shape)
            win = (s[a:, b:, c:] - s[:-a, b:, c:] - s[a:, :-b, c:] - s[a:, b:, :-c]
                   + s[:-a, :-b, c:] + s[:-a, b:, :-c] + s[a:, :-b, :-c] - s[:-a, :-b, :-c])
            self._by_width[w] = float(win.max()) / max(self.n, 1)
        return self._by_width[w]
