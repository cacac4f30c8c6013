"""Local 3D descriptors for matching points between clouds: a registry name -> factory.

Every descriptor takes an open3d cloud that already has normals and a support radius (m) and
returns an (N, D) float64 array, one row per point. Rows are scaled so that squared Euclidean
distance is the matching measure (paper 3.2).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from domains.errors import RecognitionError

#: Descriptor factory: (cloud with normals, support radius in m) -> (N, D) features.
Descriptor = Callable[[o3d.geometry.PointCloud, float], np.ndarray]

#: Weight of the colour block against the (L1-normalised, sum 1 per 3 sub-histograms) FPFH.
COLOUR_WEIGHT = 0.35


def fpfh(cloud: o3d.geometry.PointCloud, radius: float) -> np.ndarray:
    """Fast Point Feature Histograms (Rusu 2009), (N, 33), each 11-bin block sums to 1."""
    feat = o3d.pipelines.registration.compute_fpfh_feature(  # type: ignore[call-arg]
        cloud, o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=100)
    )
    data = np.asarray(feat.data, dtype=np.float64).T  # open3d stores (33, N)
    # open3d's blocks each sum to 100; scale so every block is a distribution.
    return data / 100.0


def colour_signature(cloud: o3d.geometry.PointCloud, radius: float) -> np.ndarray:
    """Mean chromaticity and brightness of each point's neighbourhood, (N, 3); zeros if no colour."""
    n = len(cloud.points)
    if not cloud.has_colors():
        return np.zeros((n, 3))
    rgb = np.clip(np.asarray(cloud.colors, dtype=np.float64), 0.0, 1.0)
    pts = np.asarray(cloud.points)
    k = min(10, n)
    dist, idx = cKDTree(pts).query(pts, k=k, distance_upper_bound=radius * 0.5)
    idx = np.where(np.isfinite(dist), idx, np.arange(n)[:, None])  # missing -> the point itself
    mean = rgb[idx].mean(axis=1)
    # Chromaticity (r, g normalised by the sum) is robust to shading; brightness kept weaker.
    s = mean.sum(axis=1, keepdims=True) + 1e-6
    chroma = mean[:, :2] / s
    bright = mean.mean(axis=1, keepdims=True)
    return np.hstack([chroma * 3.0, bright * 0.5])


def fpfh_colour(cloud: o3d.geometry.PointCloud, radius: float) -> np.ndarray:
    """FPFH with a neighbourhood colour block appended, (N, 36): a colour-aware FPFH."""
    return np.hstack([fpfh(cloud, radius), COLOUR_WEIGHT * colour_signature(cloud, radius)])


#: Disc radii (shares of the support radius) and weight of the texture block: mean colours of
#: nested discs around a point tell where on a printed face it lies, which the flat face's
#: FPFH cannot (a real Kinect box view: 1-2 % of FPFH matches right, 57 % with the discs).
TEXTURE_DISCS = (0.2, 0.4, 0.6, 0.8)
TEXTURE_WEIGHT = 20.0


def texture_signature(cloud: o3d.geometry.PointCloud, radius: float) -> np.ndarray:
    """Per point, the chromaticity and brightness (as `colour_signature`) of the mean colour
    of its neighbours within each TEXTURE_DISCS share of `radius`, (N, 3 x discs)."""
    n = len(cloud.points)
    if not cloud.has_colors():
        return np.zeros((n, 3 * len(TEXTURE_DISCS)))
    rgb = np.clip(np.asarray(cloud.colors, dtype=np.float64), 0.0, 1.0)
    pts = np.asarray(cloud.points)
    outer = TEXTURE_DISCS[-1] * radius
    k = min(n, 64)
    dist, idx = cKDTree(pts).query(pts, k=k, distance_upper_bound=outer)
    # Neighbours come sorted by distance: a disc's sum is a prefix of the running sums.
    sums = np.cumsum(rgb[np.where(np.isfinite(dist), idx, 0)], axis=1)
    rows = np.arange(n)
    blocks = []
    for share in TEXTURE_DISCS:
        count = (dist <= share * radius).sum(axis=1)  # >= 1: the point itself
        mean = sums[rows, count - 1] / count[:, None]
        s = mean.sum(axis=1, keepdims=True) + 1e-6
        blocks.append(np.hstack([mean[:, :2] / s * 3.0, mean.mean(axis=1, keepdims=True) * 0.5]))
    return np.hstack(blocks)


def fpfh_texture(cloud: o3d.geometry.PointCloud, radius: float) -> np.ndarray:
    """FPFH with the texture block appended, (N, 33 + 3 x discs); plain FPFH plus zeros when
    the cloud has no colour."""
    return np.hstack([fpfh(cloud, radius), TEXTURE_WEIGHT * texture_signature(cloud, radius)])


DESCRIPTORS: dict[str, Descriptor] = {
    "fpfh": fpfh,
    "fpfh-colour": fpfh_colour,
    "fpfh-texture": fpfh_texture,
}


def get(name: str) -> Descriptor:
    """The descriptor factory called `name`."""
    try:
        return DESCRIPTORS[name]
    except KeyError:
        raise RecognitionError(
            f"unknown descriptor {name!r}; known: {', '.join(sorted(DESCRIPTORS))}"
        ) from None
