"""Triangle meshes of catalogue objects: solids minus holes, or a mesh file.

Primitives are combined with exact mesh booleans (manifold3d) so holes are really cut: a bolt
hammered into the board's square hole sits 34 mm deep in the rendered scene. Meshes are in
the object's model frame, metres, with per-vertex colours (primitive colour or object colour;
hole walls take the object colour).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache
from typing import Any

import numpy as np
import open3d as o3d

from domains.catalogue import ObjectSpec, Primitive
from domains.errors import BackendMissing, CatalogueError

#: Longest edge (m) of the polygon approximating a circle, and the bounds on its segment count.
CIRCLE_EDGE_M = 0.002
MIN_SEGMENTS, MAX_SEGMENTS = 24, 96


def _manifold() -> Any:
    try:
        import manifold3d
    except ImportError:  # pragma: no cover - exercised only without the dependency
        raise BackendMissing(
            "mesh booleans need manifold3d (holes in catalogue parts); install it: pip install manifold3d"
        ) from None
    return manifold3d


def _segments(radius: float) -> int:
    return int(min(MAX_SEGMENTS, max(MIN_SEGMENTS, math.ceil(2.0 * math.pi * radius / CIRCLE_EDGE_M))))


def _solid(prim: Primitive, color: Sequence[float], *, grow: float = 0.0) -> Any:
    """One primitive as a coloured manifold in the model frame (``grow`` m added to every extent)."""
    mf = _manifold()
    if prim.shape == "box":
        m = mf.Manifold.cube([s + grow for s in prim.size], True)
    elif prim.shape == "cylinder":
        r, h = prim.size
        m = mf.Manifold.cylinder(h + grow, r + grow / 2.0, -1.0, _segments(r), True)
    elif prim.shape == "hexprism":
        r, h = prim.size  # manifold's 6-gon has a corner on +x, as the catalogue's prism
        m = mf.Manifold.cylinder(h + grow, r + grow / 2.0, -1.0, 6, True)
    else:
        raise CatalogueError(f"unknown primitive shape '{prim.shape}'; known: box, cylinder, hexprism")
    m = m.transform(np.asarray(prim.T, dtype=np.float64)[:3, :4])
    rgb = np.asarray(color, dtype=np.float32)
    return m.set_properties(3, lambda pos, old: rgb)


def _to_o3d(mesh: Any) -> o3d.geometry.TriangleMesh:
    vp = np.asarray(mesh.vert_properties, dtype=np.float64)
    tri = np.asarray(mesh.tri_verts, dtype=np.int32)
    out = o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(vp[:, :3]), o3d.utility.Vector3iVector(tri))
    if vp.shape[1] >= 6:
        out.vertex_colors = o3d.utility.Vector3dVector(np.clip(vp[:, 3:6], 0.0, 1.0))
    return out


def _primitive_mesh(spec: ObjectSpec) -> o3d.geometry.TriangleMesh:
    mf = _manifold()
    solids = [_solid(p, p.color or spec.color) for p in spec.primitives if not p.subtract]
    holes = [_solid(p, spec.color) for p in spec.primitives if p.subtract]
    body = mf.Manifold.batch_boolean(solids, mf.OpType.Add) if len(solids) > 1 else solids[0]
    if holes:
        cut = mf.Manifold.batch_boolean(holes, mf.OpType.Add) if len(holes) > 1 else holes[0]
        body = body - cut
    if body.is_empty():
        raise CatalogueError(f"{spec.id}: the holes remove the whole object")
    return _to_o3d(body.to_mesh())


def _file_mesh(spec: ObjectSpec) -> o3d.geometry.TriangleMesh:
    assert spec.mesh is not None
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        mesh = o3d.io.read_triangle_mesh(spec.mesh)
    if len(mesh.triangles) == 0:
        raise CatalogueError(f"{spec.id}: mesh file {spec.mesh} holds no triangles (or cannot be read)")
    mesh = o3d.geometry.TriangleMesh(mesh.vertices, mesh.triangles)  # drop textures/uv: colour by vertex
    mesh.scale(spec.mesh_scale, center=np.zeros(3))
    mesh.paint_uniform_color(spec.color)
    return mesh


@lru_cache(maxsize=64)
def _cached(spec: ObjectSpec) -> o3d.geometry.TriangleMesh:
    parts = []
    if spec.primitives:
        parts.append(_primitive_mesh(spec))
    if spec.mesh is not None:
        parts.append(_file_mesh(spec))
    mesh = parts[0]
    for extra in parts[1:]:
        mesh += extra
    mesh.compute_triangle_normals()
    mesh.compute_vertex_normals()
    return mesh


def object_mesh(spec: ObjectSpec) -> o3d.geometry.TriangleMesh:
    """The object's mesh in its model frame (m) with vertex colours; holes cut. A new copy each call."""
    return o3d.geometry.TriangleMesh(_cached(spec))


def assembly_mesh(scene: Sequence[tuple[ObjectSpec, np.ndarray]]) -> o3d.geometry.TriangleMesh:
    """Meshes of several objects placed at ``T_world_obj`` (4x4), merged into one mesh."""
    if not scene:
        raise CatalogueError("assembly_mesh: no objects given")
    out = o3d.geometry.TriangleMesh()
    for spec, T in scene:
        m = object_mesh(spec)
        m.transform(np.asarray(T, dtype=np.float64))
        out += m
    return out


def mesh_bounds(spec: ObjectSpec) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned bounds (min (3,), max (3,)) of the object's mesh in its model frame (m)."""
    v = np.asarray(_cached(spec).vertices)
    return v.min(axis=0), v.max(axis=0)


def resting_pose(spec: ObjectSpec, bounds: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """T_turntable_obj of the object standing in its catalogue orientation, centred on the axis.

    The object's lowest point touches the turntable top and its bounding box is centred on the
    rotation axis: the placement PAD assumes when an object is scanned (models come out in
    the turntable frame; this pose maps the object's own frame into it).
    """
    lo, hi = bounds if bounds is not None else mesh_bounds(spec)
    T = np.eye(4)
    # rounded to 1 um: mesh vertices are float32, the catalogue's numbers are exact
    T[:3, 3] = np.round([-(lo[0] + hi[0]) / 2.0, -(lo[1] + hi[1]) / 2.0, -lo[2]], 6) + 0.0
    return T
