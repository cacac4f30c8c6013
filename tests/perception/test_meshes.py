"""Catalogue meshes: real holes, colours, metres; user objects from TOML with a mesh file."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from domains.catalogue import load_catalogue, parse_catalogue
from perception.meshes import assembly_mesh, mesh_bounds, object_mesh, resting_pose


@pytest.fixture(scope="module")
def cat():
    return load_catalogue()


def _cast(mesh: o3d.geometry.TriangleMesh, origins, directions) -> np.ndarray:
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    rays = np.hstack([np.asarray(origins, float), np.asarray(directions, float)]).astype(np.float32)
    return scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()


def _T(x=0.0, y=0.0, z=0.0) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def test_every_catalogue_object_has_a_coloured_mesh_of_its_size(cat) -> None:
    for spec in cat:
        mesh = object_mesh(spec)
        assert len(mesh.triangles) > 10 and mesh.has_vertex_colors(), spec.id
        lo, hi = mesh_bounds(spec)
        blo, bhi = spec.bounds()
        # within the catalogue's (conservative, box-shaped) bounds and filling them
        assert (lo >= blo - 1e-6).all() and (hi <= bhi + 1e-6).all(), spec.id
        assert ((hi - lo) > 0.85 * (bhi - blo)).all(), spec.id
    board = object_mesh(cat.get("baseboard"))
    assert np.allclose(np.asarray(board.vertex_colors).mean(axis=0), cat.get("baseboard").color, atol=1e-6)


def test_board_holes_are_through_and_the_hammered_bolt_sits_34_mm_deep(cat) -> None:
    board = object_mesh(cat.get("baseboard"))
    up = [0.0, 0.0, 1.0]
    # from below: the square hole (x = 43 mm) and the round one (x = -45 mm) are open ...
    t = _cast(board, [[0.043, 0.0, -0.1], [-0.045, 0.0, -0.1], [0.0, 0.0, -0.1]], [up, up, up])
    assert np.isinf(t[0]) and np.isinf(t[1])
    assert np.isclose(t[2], 0.1 - 0.045, atol=1e-6)  # ... solid wood between them
    # hammered: bolt frame at (43, 0, -34) mm in the board frame (Table 4, S2)
    scene = assembly_mesh([(cat.get("baseboard"), np.eye(4)), (cat.get("bolt"), _T(0.043, 0.0, -0.034))])
    t = _cast(scene, [[0.043, 0.0, -0.1], [0.043, 0.0, 0.1]], [up, [0.0, 0.0, -1.0]])
    assert np.isclose(-0.1 + t[0], -0.040, atol=1e-6)  # bolt tip 40 mm below the board top
    assert np.isclose(0.1 - t[1], 0.010, atol=1e-6)  # head top 10 mm proud: underside seated
    # the shank lies inside the hole, not inside the wood
    bolt = object_mesh(cat.get("bolt"))
    bolt.transform(_T(0.043, 0.0, -0.034))
    inside = cat.get("baseboard").contains(np.asarray(bolt.vertices) * [1, 1, 1] + [0, 0, 1e-4])
    assert not inside.any()


def test_blind_hole_is_blind(cat) -> None:
    board = object_mesh(cat.get("baseboard"))
    t = _cast(board, [[0.068, 0.018, 0.1]], [[0.0, 0.0, -1.0]])
    assert np.isclose(t[0], 0.1 + 0.015, atol=1e-4)  # 15 mm deep, then wood


def test_resting_pose_puts_the_object_on_the_turntable_centred(cat) -> None:
    spec = cat.get("bolt")
    T = resting_pose(spec)
    v = np.asarray(object_mesh(spec).transform(T).vertices)
    assert np.isclose(v[:, 2].min(), 0.0, atol=1e-9)
    assert np.allclose((v[:, :2].min(axis=0) + v[:, :2].max(axis=0)) / 2, 0.0, atol=1e-9)


def test_user_object_from_toml_with_the_real_ycb_mesh(tmp_path, reference_dir) -> None:
    obj = reference_dir / "meshes" / "YcbMustardBottle" / "textured_simple_reoriented.obj"
    toml = tmp_path / "mine.toml"
    toml.write_text(
        f'format = "pad.catalogue/1"\n[mustard]\nkind = "part"\ncolor = [0.95, 0.85, 0.1]\nmass = 0.6\n'
        f'mesh = "{obj.as_posix()}"\n'
    )
    spec = parse_catalogue(toml.read_text(), source=toml).get("mustard")
    mesh = object_mesh(spec)
    assert len(mesh.triangles) > 1000
    lo, hi = mesh_bounds(spec)
    size = hi - lo
    assert 0.15 < size.max() < 0.25  # a mustard bottle, ~19 cm, in metres
    assert np.allclose(np.asarray(mesh.vertex_colors)[0], [0.95, 0.85, 0.1])
