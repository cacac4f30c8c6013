"""Solid primitives of an object and their decomposition into MuJoCo geoms (holes as compound geometry).

MuJoCo collides convex primitives only, so a box with holes becomes several boxes around square
openings, and a cylinder with a coaxial bore becomes a ring of boxes.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Segments of a ring (a cylinder with a coaxial bore).
RING_SEGMENTS = 8


@dataclass(frozen=True)
class Solid:
    """One primitive in an object's model frame.

    kind: "box" (size = half extents, m) or "cylinder" (size = (radius, half_length), m, axis = local z).
    pose: (4,4) pose of the primitive in the model frame. subtract: a hole (removed material).
    """

    kind: str
    size: tuple[float, ...]
    pose: np.ndarray = field(default_factory=lambda: np.eye(4))
    subtract: bool = False


@dataclass(frozen=True)
class GeomSpec:
    """One convex MuJoCo geom: "box" (half extents) or "cylinder" (radius, half length), pose in model frame."""

    kind: str
    size: tuple[float, ...]
    pose: np.ndarray


def decompose(solids: list[Solid] | tuple[Solid, ...]) -> list[GeomSpec]:
    """Additive solids minus the subtracted ones, as convex geoms (holes along a solid's z axis only)."""
    holes = [s for s in solids if s.subtract]
    out: list[GeomSpec] = []
    for s in solids:
        if s.subtract:
            continue
        if s.kind == "box":
            out.extend(_box_minus(s, holes))
        elif s.kind == "cylinder":
            out.extend(_cylinder_minus(s, holes))
        else:
            raise ValueError(f"unknown solid kind {s.kind!r}; known: box, cylinder")
    return out


def _hole_in_local(solid: Solid, hole: Solid) -> tuple[float, float, float, float, float] | None:
    """(cx, cy, half_width, z_lo, z_hi) of a hole parallel to the solid's z axis, in its frame."""
    T = np.linalg.inv(solid.pose) @ hole.pose
    if abs(abs(T[2, 2]) - 1.0) > 1e-6:
        return None  # not parallel: not representable with boxes; the hole is ignored
    half_width = hole.size[0] if hole.kind == "cylinder" else max(hole.size[0], hole.size[1])
    half_len = hole.size[1] if hole.kind == "cylinder" else hole.size[2]
    cx, cy, cz = T[:3, 3]
    return float(cx), float(cy), float(half_width), float(cz - half_len), float(cz + half_len)


def _box_minus(box: Solid, holes: list[Solid]) -> list[GeomSpec]:
    hx, hy, hz = box.size
    cuts = []
    for h in holes:
        local = _hole_in_local(box, h)
        if local is None:
            continue
        cx, cy, w, lo, hi = local
        lo, hi = max(lo, -hz), min(hi, hz)
        if hi <= lo or abs(cx) - w >= hx or abs(cy) - w >= hy:
            continue
        cuts.append((cx, cy, w, lo, hi))
    if not cuts:
        return [GeomSpec("box", (hx, hy, hz), box.pose)]
    # z layers where the set of open holes is constant
    zs = sorted({-hz, hz, *(c[3] for c in cuts), *(c[4] for c in cuts)})
    out: list[GeomSpec] = []
    for z0, z1 in zip(zs[:-1], zs[1:], strict=True):
        if z1 - z0 < 1e-9:
            continue
        zm = 0.5 * (z0 + z1)
        open_ = [c for c in cuts if c[3] <= zm <= c[4]]
        for x0, x1, y0, y1 in _rect_minus_squares(hx, hy, [(c[0], c[1], c[2]) for c in open_]):
            T = np.eye(4)
            T[:3, 3] = [(x0 + x1) / 2, (y0 + y1) / 2, zm]
            out.append(GeomSpec("box", ((x1 - x0) / 2, (y1 - y0) / 2, (z1 - z0) / 2), box.pose @ T))
    return out


def _rect_minus_squares(
    hx: float, hy: float, squares: list[tuple[float, float, float]]
) -> list[tuple[float, float, float, float]]:
    """The rectangle [-hx,hx]x[-hy,hy] minus square openings, as rectangles (x0, x1, y0, y1)."""
    xs = sorted(
        {
            -hx,
            hx,
            *(min(max(c - w, -hx), hx) for c, _, w in squares),
            *(min(max(c + w, -hx), hx) for c, _, w in squares),
        }
    )
    ys = sorted(
        {
            -hy,
            hy,
            *(min(max(c - w, -hy), hy) for _, c, w in squares),
            *(min(max(c + w, -hy), hy) for _, c, w in squares),
        }
    )
    rects = []
    for y0, y1 in zip(ys[:-1], ys[1:], strict=True):
        if y1 - y0 < 1e-9:
            continue
        ym = 0.5 * (y0 + y1)
        run: list[float] | None = None
        for x0, x1 in zip(xs[:-1], xs[1:], strict=True):
            if x1 - x0 < 1e-9:
                continue
            xm = 0.5 * (x0 + x1)
            void = any(abs(xm - cx) < w and abs(ym - cy) < w for cx, cy, w in squares)
            if void:
                if run is not None:
                    rects.append((run[0], run[1], y0, y1))
                    run = None
            elif run is None:
                run = [x0, x1]
            else:
                run[1] = x1
        if run is not None:
            rects.append((run[0], run[1], y0, y1))
    return rects


def _cylinder_minus(cyl: Solid, holes: list[Solid]) -> list[GeomSpec]:
    r, half = cyl.size
    for h in holes:
        local = _hole_in_local(cyl, h)
        if local is None:
            continue
        cx, cy, w, lo, hi = local
        if np.hypot(cx, cy) < 1e-6 and lo <= -half + 1e-9 and hi >= half - 1e-9 and w < r:
            return _ring(cyl, w, r, half)
    return [GeomSpec("cylinder", (r, half), cyl.pose)]


def _ring(cyl: Solid, r_in: float, r_out: float, half: float) -> list[GeomSpec]:
    out = []
    rm, t = 0.5 * (r_in + r_out), 0.5 * (r_out - r_in)
    tangential = r_out * np.tan(np.pi / RING_SEGMENTS)
    for k in range(RING_SEGMENTS):
        a = 2 * np.pi * k / RING_SEGMENTS
        T = np.eye(4)
        T[:3, :3] = [[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]
        T[:3, 3] = [rm * np.cos(a), rm * np.sin(a), 0.0]
        out.append(GeomSpec("box", (t, tangential, half), cyl.pose @ T))
    return out
