"""Clouds made ready for registration: finite copies with their colours, the working voxel
chosen from the data, and `Prepared` (downsampled points, normals, descriptors, the trees and
estimates the stages build on first use).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import open3d as o3d

from domains.errors import CloudError
from perception import features
from perception.clouds import voxel_down
from perception.icp import strided, subsample
from perception.io import as_points
from perception.kdtree import KDTree, LazyNormals, bounds, estimate_normals, voxel_cells
from perception.overlap import isolated

#: Fewest finite points a cloud must have to be registered.
MIN_POINTS = 10
#: With target normals from this many spacings (or times its noise) around each point, the
#: polish (`registration._polish`) matches within a few spacings.
POLISH_NORMAL_RADIUS = 4.0
POLISH_NORMAL_NOISE = 4.0
#: Points the noise estimate looks at.
NOISE_SAMPLES = 200


@dataclass(frozen=True)
class Prepared:
    """A cloud ready for registration: downsampled points with normals and descriptors."""

    down: o3d.geometry.PointCloud
    #: (N, D) descriptors of `down`'s points.
    feats: np.ndarray
    #: Full-resolution cloud (cleaned).
    full: o3d.geometry.PointCloud
    voxel: float
    #: Half-voxel copy of `full` (or a copy of it when small): fine ICP, scoring.
    fine: o3d.geometry.PointCloud

    # The trees are built on first use: a registration's source needs neither.
    @functools.cached_property
    def down_tree(self) -> KDTree:
        """k-d tree of `down`'s points."""
        return KDTree(np.asarray(self.down.points))

    @functools.cached_property
    def fine_tree(self) -> KDTree:
        """k-d tree of `fine`'s points."""
        return KDTree(np.asarray(self.fine.points))

    @functools.cached_property
    def spacing(self) -> float:
        """Median point spacing (m) of `full`: the data's own resolution."""
        return point_spacing(np.asarray(self.full.points))

    @functools.cached_property
    def full_tree(self) -> KDTree:
        """k-d tree of `full`'s points."""
        return KDTree(np.asarray(self.full.points))

    @functools.cached_property
    def full_lazy_normals(self) -> LazyNormals:
        """Normals of `full` where a polishing source reaches (unoriented)."""
        radius = max(POLISH_NORMAL_RADIUS * self.spacing, POLISH_NORMAL_NOISE * self.noise)
        return LazyNormals(len(self.full.points), radius, 30)

    @functools.cached_property
    def noise(self) -> float:
        """The surface's roughness (m): RMS distance of `full`'s points from their local plane
        within half a voxel (the median over NOISE_SAMPLES strided points); sensor noise."""
        pts = np.asarray(self.full.points)
        count, cov = self.full_tree.spread_within(pts[strided(len(pts), NOISE_SAMPLES)], 0.5 * self.voxel)
        ok = count >= 10
        return float(np.sqrt(max(np.median(np.linalg.eigvalsh(cov[ok])[:, 0]), 0.0))) if ok.any() else 0.0

    @functools.cached_property
    def fine_lazy_normals(self) -> LazyNormals:
        """`fine_normals` as fine ICP needs them: only where a source reaches, unoriented."""
        return LazyNormals(len(self.fine.points), 1.5 * self.voxel, 40)

    @functools.cached_property
    def fine_normals(self) -> np.ndarray:
        """(N,3) unit normals of `fine`, oriented outward; computed on first use (only an ICP
        target needs them, and normal estimation is a large share of `prepare`)."""
        # A radius (not 10 neighbours) so normals average over the sensor noise.
        normals = estimate_normals(self.fine_tree, 1.5 * self.voxel, 40)
        return _outward(np.asarray(self.fine.points), normals)


# ----------------------------------------------------------------------------- cloud input


def points_colours(cloud: object) -> tuple[np.ndarray, np.ndarray | None]:
    """(N,3) finite xyz (m) and (N,3) rgb in [0,1] or None; empty clouds give (0,3) points."""
    try:
        return as_points(cloud)  # type: ignore[arg-type]
    except CloudError as err:
        # Empty and all-NaN clouds are reported by `clean_pcd` with the count it needs.
        if "empty" in str(err) or "no finite" in str(err):
            return np.empty((0, 3)), None
        raise


def to_pcd(pts: np.ndarray, rgb: np.ndarray | None = None) -> o3d.geometry.PointCloud:
    """An open3d cloud from (N,3) points and optional (N,3) colours."""
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.ascontiguousarray(pts)))
    if rgb is not None and len(rgb) == len(pts):
        pcd.colors = o3d.utility.Vector3dVector(np.ascontiguousarray(rgb))
    return pcd


def clean_pcd(cloud: object, what: str = "cloud") -> o3d.geometry.PointCloud:
    """A finite open3d copy of `cloud`; CloudError when it has fewer than MIN_POINTS points."""
    pts, rgb = points_colours(cloud)
    if len(pts) < MIN_POINTS:
        raise CloudError(
            f"{what} has {len(pts)} finite points; at least {MIN_POINTS} are needed to register"
        )
    return to_pcd(pts, rgb)


def without_isolated(pcd: o3d.geometry.PointCloud) -> o3d.geometry.PointCloud:
    """`pcd` without its isolated points (`overlap.isolated`: sensor outliers, clutter in the
    air), which would otherwise be keypoints with meaningless normals and descriptors: in a
    view with a tenth of its points as uniform clutter, about half the keypoints."""
    pts = np.asarray(pcd.points)
    drop = isolated(pts)
    if not drop.any() or int((~drop).sum()) < MIN_POINTS:
        return pcd
    return pcd.select_by_index(np.flatnonzero(~drop).tolist())


def point_spacing(pts: np.ndarray, sample: int = 2000) -> float:
    """Median nearest-neighbour distance (m) of (a deterministic subsample of) the points."""
    return float(np.median(KDTree(pts).nearest_other(strided(len(pts), sample))))


def choose_voxel(source: np.ndarray, target: np.ndarray) -> float:
    """A voxel size (m) from the data: 1/30 of the smaller cloud's diagonal, >= 1.5x spacing,
    made finer (down to the spacing rule) until both clouds occupy MIN_KEYPOINTS voxels."""
    source = np.ascontiguousarray(source, dtype=np.float64)
    target = np.ascontiguousarray(target, dtype=np.float64)
    corners = [bounds(x) for x in (source, target)]
    diag = min(float(np.linalg.norm(hi - lo)) for lo, hi in corners)
    if diag <= 0:
        raise CloudError("cloud has no extent (all points coincide)")
    # The spacing only matters when it is large. Its sample's spacing among themselves bounds
    # it from above (a point's nearest neighbour among all points is at least as near) and is
    # much cheaper than a tree of a 20,000-point model: when the bound already settles the
    # answer, the exact spacing is not needed (same value either way).
    bound = max(_spacing_bound(source), _spacing_bound(target))
    spacing: list[float] = []  # the exact spacing, computed at most once

    def exact() -> float:
        if not spacing:
            spacing.append(max(point_spacing(source), point_spacing(target)))
        return spacing[0]

    if bound < diag / 4 and 1.5 * bound <= max(diag / 30.0, 1e-5):
        voxel = float(max(diag / 30.0, 1e-5))
    else:
        sp = exact()
        voxel = float(max(diag / 30.0, 1.5 * sp, 1e-5)) if sp < diag / 4 else diag / 8.0
    # Enough keypoints for the features: a scene (a table with a mug) or a thin part's view
    # covers few voxels of its diagonal's 1/30 (a 1.2 m table at 70 mm: the mug 1.4 voxels).
    # Voxels on a surface grow with 1/voxel^2; never below the spacing rule.
    # Cells anchored at each cloud's own corner.
    n = min(occupied_voxels(x - lo, voxel) for x, (lo, _) in zip((source, target), corners, strict=True))
    if n >= MIN_KEYPOINTS:
        return voxel
    want = voxel * math.sqrt(n / MIN_KEYPOINTS)
    # The bound (>= the spacing) clearing `want` settles the floor without the exact spacing.
    floor = 1.5 * bound if 1.5 * bound <= want else 1.5 * exact()
    return float(min(voxel, max(want, floor, 1e-5)))


#: Fewest occupied voxels the smaller cloud should have at the chosen voxel.
MIN_KEYPOINTS = 600


def occupied_voxels(pts: np.ndarray, voxel: float) -> int:
    """How many cells floor(pts / voxel) the (N,3) points fill: the keypoints a voxel leaves."""
    keys, dims = voxel_cells(np.ascontiguousarray(pts, dtype=np.float64), voxel)
    if float(dims[0]) * float(dims[1]) * float(dims[2]) >= 2.0**62:  # a far outlier: rows
        return int(len(np.unique(keys, axis=0)))
    # One integer per voxel: a 1-D unique is several times cheaper than unique rows.
    return int(len(np.unique((keys[:, 0] * dims[1] + keys[:, 1]) * dims[2] + keys[:, 2])))


def _spacing_bound(pts: np.ndarray, sample: int = 2000) -> float:
    """An upper bound of `point_spacing(pts, sample)`: the same sample's median spacing among
    themselves (equal to it when the cloud has at most `sample` points)."""
    sub = subsample(pts, sample)
    return float(np.median(KDTree(sub).nearest_other(np.arange(len(sub)))))


# ----------------------------------------------------------------------------- preparation


def prepare(
    cloud: o3d.geometry.PointCloud, voxel: float, descriptor: str = "fpfh"
) -> Prepared:
    """Downsample `cloud` at `voxel` (m), estimate normals, compute descriptors."""
    down = voxel_down(cloud, voxel)
    if len(down.points) < 3:
        raise CloudError(f"cloud has fewer than 3 points at voxel {voxel * 1000:.2f} mm")
    down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2.5 * voxel, max_nn=30))
    # open3d's normals here, not the compiled ones (equal to 1e-5 deg): FPFH bins are that
    # sensitive, so the consensus samples differ and single outcomes change, in both directions.
    down.normals = o3d.utility.Vector3dVector(_outward(np.asarray(down.points), np.array(down.normals)))
    feats = features.get(descriptor)(down, 5.0 * voxel)
    full = cloud
    # Fine copy at half the voxel (or the cloud itself when it is small): fine ICP, scoring.
    fine = voxel_down(cloud, voxel / 2.0) if len(cloud.points) > 4 * len(down.points) else o3d.geometry.PointCloud(cloud)
    return Prepared(down=down, feats=feats, full=full, voxel=voxel, fine=fine)


def _outward(pts: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """`normals` (modified in place and returned) flipped to point away from the centroid."""
    flip = np.einsum("ij,ij->i", normals, pts - pts.mean(axis=0)) < 0
    normals[flip] *= -1.0
    return normals
