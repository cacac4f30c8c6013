"""The parts catalogue: the bundled eleven objects, the geometry of Table 4, and file errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from domains.catalogue import (
    DEFAULT_CATALOGUE,
    Catalogue,
    load_catalogue,
    parse_catalogue,
    read_catalogue,
    symmetry_rotations,
)
from domains.errors import CatalogueError
from domains.skills import read_skill_script
from domains.vocabulary import OBJECT_IDS, TOOL_FOR_ACTION

PAPER = Path(__file__).resolve().parents[2] / "domains" / "assembly" / "scenarios" / "paper.json"

MINIMAL = """
[block]
kind = "part"
color = [0.5, 0.5, 0.5]
mass = 0.1
[[block.primitives]]
shape = "box"
size = [0.02, 0.02, 0.02]
"""


def _points(spec, step: float = 0.0005) -> np.ndarray:
    """Cell centres of a regular grid that lie inside the object (model frame)."""
    lo, hi = spec.bounds()
    axes = [np.arange(a + step / 2, b, step) for a, b in zip(lo, hi, strict=True)]
    P = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return P[spec.contains(P)]


def _apply(T: np.ndarray, P: np.ndarray) -> np.ndarray:
    return P @ T[:3, :3].T + T[:3, 3]


@pytest.fixture(scope="module")
def cat() -> Catalogue:
    return load_catalogue()


def test_bundled_catalogue_has_the_papers_eleven_objects(cat: Catalogue) -> None:
    assert sorted(cat.ids()) == sorted(OBJECT_IDS)
    assert [o.id for o in cat.parts()] == ["baseboard", "bolt", "nut", "screw"]
    for o in cat:
        assert all(0.0 <= c <= 1.0 for c in o.color) and o.mass > 0
        assert o.templates == (4 if o.symmetry.is_none else 2)
        assert o.marker_T.shape == (4, 4) and len(o.grasps) >= 1
        for g in o.grasps:  # overhead: approach axis points down
            assert g[:3, 2] @ np.array([0.0, 0.0, -1.0]) > 0.99
    for action, tool in TOOL_FOR_ACTION.items():
        if tool is not None:
            assert [t.id for t in cat.tool_for(action)] == [tool]


def test_markers_sit_on_a_surface_and_grasps_on_the_object(cat: Catalogue) -> None:
    for o in cat:
        M = o.marker_T
        below = M[:3, 3] - 0.0005 * M[:3, 2]
        above = M[:3, 3] + 0.0005 * M[:3, 2]
        assert o.contains(below[None])[0] and not o.contains(above[None])[0], o.id
        lo, hi = o.bounds()
        for g in o.grasps:
            assert np.all(g[:3, 3] >= lo) and np.all(g[:3, 3] <= hi), o.id
        if o.tip_T is not None:
            assert np.all(o.tip_T[:3, 3] >= lo - 1e-9) and np.all(o.tip_T[:3, 3] <= hi + 1e-9), o.id


def test_symmetries_are_bolt_4_nut_6_screw_2(cat: Catalogue) -> None:
    assert {o.id: o.symmetry.order for o in cat.parts()} == {"baseboard": 1, "bolt": 4, "nut": 6, "screw": 2}
    rots = symmetry_rotations(cat.get("bolt"))
    assert len(rots) == 4 and np.allclose(rots[0], np.eye(4))
    assert math.isclose(math.degrees(math.atan2(rots[1][1, 0], rots[1][0, 0])), 90.0)


@pytest.mark.parametrize("oid", ["bolt", "nut", "screw"])
def test_symmetry_motions_map_the_geometry_onto_itself(cat: Catalogue, oid: str) -> None:
    spec = cat.get(oid)
    P = _points(spec, 0.001)
    for G in symmetry_rotations(spec)[1:]:
        assert spec.contains(_apply(G, P)).mean() > 0.97  # grid cells on the rim may fall out


def test_board_has_no_hidden_flip_symmetry(cat: Catalogue) -> None:
    board = cat.get("baseboard")
    P = _points(board, 0.002)
    flip = np.diag([1.0, -1.0, -1.0, 1.0])
    flip[2, 3] = -0.045  # 180 degrees about X through the board's mid-plane
    assert board.contains(_apply(flip, P)).mean() < 0.9999


def test_masses_equal_density_times_volume_for_parts(cat: Catalogue) -> None:
    density = {"baseboard": 500.0, "bolt": 1050.0, "nut": 1050.0, "screw": 1050.0}
    for oid, rho in density.items():
        spec = cat.get(oid)
        assert spec.mass == pytest.approx(rho * spec.volume(), rel=2e-3)
    bolt = cat.get("bolt")  # analytic: 20x20x10 mm head + 10 mm x 40 mm shank
    assert bolt.volume() == pytest.approx(0.02 * 0.02 * 0.01 + math.pi * 0.005**2 * 0.04, rel=0.02)


def _truth_pose(script, i: int) -> np.ndarray:
    return np.asarray(script.steps[i].state.matrix)


def test_table4_states_are_physically_realised(cat: Catalogue) -> None:
    """Ground-truth states place the parts in the holes, seated, without interpenetration."""
    s = read_skill_script(PAPER)
    board, bolt, nut, screw = (cat.get(k) for k in ("baseboard", "bolt", "nut", "screw"))
    Pb, Pn, Ps = _points(bolt), _points(nut), _points(screw)
    # S1: bolt tip just inside the square hole, head well above the board.
    B1 = _apply(_truth_pose(s, 0), Pb)
    assert not board.contains(B1).any()
    assert -0.010 < B1[:, 2].min() < 0.0
    # S2, S3: 34 mm deeper, head underside seated on the board top, tip inside the board.
    for i in (1, 2):
        B = _apply(_truth_pose(s, i), Pb)
        assert not board.contains(B).any()
        head = B[B[:, 2] > 0.0]
        assert head[:, 2].min() < 0.0006  # touching within one grid cell
        assert B[:, 2].min() > -0.045
    # S4: nut on the board top over the round hole.
    N = _apply(_truth_pose(s, 3), Pn)
    assert not board.contains(N).any() and N[:, 2].min() < 0.0006
    # S5: the screw tip is inside the nut's bore; S6: 51 mm down, head on the nut.
    S5 = _apply(_truth_pose(s, 4), Ps)
    assert 0.0 < S5[:, 2].min() < 0.012
    assert not nut.contains(S5 - [-0.045, 0.0, 0.0]).any()
    S6 = _apply(_truth_pose(s, 5), Ps)
    assert not board.contains(S6).any() and not nut.contains(S6 - [-0.045, 0.0, 0.0]).any()
    assert S6[:, 2].min() > -0.045
    head = S6[S6[:, 2] > 0.012]
    assert head[:, 2].min() < 0.0126
    # The pitch makes eight half turns cover the 51 mm.
    assert screw.thread_pitch is not None and 8 * 0.5 * screw.thread_pitch == pytest.approx(0.051)


def test_wrench_and_screwdriver_fit_the_fasteners(cat: Catalogue) -> None:
    jaw = [h for h in cat.get("wrench").holes if h.shape == "box"][0]
    assert 0.020 < min(jaw.size[:2]) < 0.021  # the bolt head is 20 mm across
    blade = cat.get("screwdriver").primitives[-1]
    slot = cat.get("screw").holes[0]
    assert blade.size[2] < slot.size[1]  # blade thickness < slot width


def test_user_file_overrides_and_extends_the_bundled_catalogue(tmp_path: Path) -> None:
    f = tmp_path / "mine.toml"
    f.write_text(MINIMAL + '\n[bolt]\nkind = "part"\ncolor = [1, 0, 0]\nmass = 0.5\n'
                 '[[bolt.primitives]]\nshape = "cylinder"\nradius = 0.01\nheight = 0.05\n')
    cat = load_catalogue(f)
    assert "block" in cat and "hammer" in cat and cat.get("bolt").mass == 0.5
    assert cat.sources == (DEFAULT_CATALOGUE, f)
    only = load_catalogue(f, include_default=False)
    assert sorted(only.ids()) == ["block", "bolt"]


def test_mesh_objects_resolve_relative_paths_and_need_a_mass(tmp_path: Path) -> None:
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "mug.ply").write_text("ply\n")
    f = tmp_path / "mesh.toml"
    f.write_text('[mug]\nkind = "part"\ncolor = [1, 1, 1]\nmass = 0.3\nmesh = "m/mug.ply"\nmesh_scale = 0.001\n')
    spec = read_catalogue(f).get("mug")
    assert spec.mesh == (tmp_path / "m" / "mug.ply").resolve() and spec.mesh_scale == 0.001
    f.write_text('[mug]\nkind = "part"\ncolor = [1, 1, 1]\ndensity = 900.0\nmesh = "m/mug.ply"\n')
    with pytest.raises(CatalogueError, match="mesh-only object needs 'mass'"):
        read_catalogue(f)


def test_density_gives_the_mass(tmp_path: Path) -> None:
    cat = parse_catalogue(MINIMAL.replace("mass = 0.1", "density = 1000.0"))
    assert cat.get("block").mass == pytest.approx(1000.0 * 0.02**3, rel=1e-6)


def test_get_unknown_id_lists_known(cat: Catalogue) -> None:
    with pytest.raises(CatalogueError, match="unknown object 'scew'; known: baseboard, bolt"):
        cat.get("scew")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[block\nkind", "invalid TOML: .*line 1"),
        (MINIMAL.replace("kind =", "kin ="), r"block\.kin: unknown key; known: kind"),
        (MINIMAL.replace('"part"', '"widget"'), r"block\.kind: expected one of part, tool"),
        (MINIMAL.replace('"box"', '"sphere"'), r"unknown shape 'sphere'; known: box, cylinder, hexprism"),
        (MINIMAL.replace("[0.02, 0.02, 0.02]", "[0.02, -0.02, 0.02]"), r"size\[1\]: must be > 0"),
        (MINIMAL.replace("[0.02, 0.02, 0.02]", "[0.02, 0.02]"), r"size: expected a list of 3 numbers"),
        (MINIMAL.replace("[0.5, 0.5, 0.5]", "[2, 0, 0]"), r"color: RGB components must be in \[0, 1\]"),
        (MINIMAL.replace("mass = 0.1", ""), r"needs 'mass' \(kg\) or 'density'"),
        (MINIMAL.replace("mass = 0.1", "mass = 0.1\nsymmetry = 3"), r'block\.symmetry: expected "none"'),
        (MINIMAL.replace("mass = 0.1", 'mass = 0.1\nsymmetry = { axis = "w", order = 2 }'), r"unknown axis 'w'"),
        (MINIMAL.replace("mass = 0.1", 'mass = 0.1\nsymmetry = { axis = "z", order = 0 }'), r"order: expected an integer >= 1"),
        (MINIMAL.replace("mass = 0.1", 'mass = 0.1\nmarker = { pos = [0, 0] }'), r"marker\.pos: expected a list of 3"),
        (MINIMAL.replace('shape = "box"', 'shape = "box"\nradius = 0.1'), r"a box takes size, not radius"),
        (MINIMAL.replace('shape = "box"', 'shape = "box"\nsubtract = true'), r"every primitive is subtracted"),
        (MINIMAL.replace("mass = 0.1", 'mass = 0.1\nactions = ["hamering"]'), r"unknown action 'hamering'; known:"),
        (MINIMAL.replace("mass = 0.1", 'mass = 0.1\nmesh = "nothere.stl"'), r"mesh: no such file"),
        (MINIMAL.replace("mass = 0.1", 'mass = 0.1\nmesh = "a.fbx"'), r"unsupported mesh format '.fbx'"),
        ('format = "pad.catalogue/9"\n' + MINIMAL, r"unknown format"),
        ("title = 3\n", r"title: expected a table"),
        ("", r"no objects defined"),
        (MINIMAL.replace("[block]", "[Block]").replace("block.", "Block."), r"object ids must be lower-case"),
    ],
)
def test_rejects_malformed_catalogue(text: str, message: str) -> None:
    with pytest.raises(CatalogueError, match=r"^u\.toml: error: .*" + message):
        parse_catalogue(text, source="u.toml")


def test_rejects_missing_binary_and_folder_files(tmp_path: Path) -> None:
    with pytest.raises(CatalogueError, match="no such file"):
        read_catalogue(tmp_path / "none.toml")
    with pytest.raises(CatalogueError, match="is a folder"):
        read_catalogue(tmp_path)
    b = tmp_path / "b.toml"
    b.write_bytes(b"\xff\xfe\x00\x01")
    with pytest.raises(CatalogueError, match="not a UTF-8 text file"):
        read_catalogue(b)


def test_user_object_from_the_real_ycb_mesh(tmp_path: Path, reference_dir: Path) -> None:
    mesh = reference_dir / "meshes" / "YcbMustardBottle" / "textured_simple_reoriented.obj"
    f = tmp_path / "ycb.toml"
    f.write_text(
        "[mustard-bottle]\nkind = \"part\"\ncolor = [0.95, 0.85, 0.1]\nmass = 0.6\n"
        f"mesh = \"{mesh.as_posix()}\"\nsymmetry = \"none\"\n"
        "grasps = [{ pos = [0.0, 0.0, 0.1], euler_deg = [180.0, 0.0, 0.0] }]\n"
    )
    cat = load_catalogue(f)
    spec = cat.get("mustard-bottle")
    assert spec.mesh == mesh.resolve() and spec.primitives == () and spec.templates == 4
    assert len(cat) == 12 and "bolt" in cat
