"""perception.recognition: finding known objects in rendered scenes."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from domains.errors import RecognitionError
from perception.recognition import Recognizer
from perception.sim.camera import Body, RGBDCamera, look_at

CAM = RGBDCamera()


def _box(sx: float, sy: float, sz: float, col: tuple[float, float, float]) -> o3d.geometry.TriangleMesh:
    m = o3d.geometry.TriangleMesh.create_box(sx, sy, sz)
    m.translate((-sx / 2, -sy / 2, 0.0))
    m.paint_uniform_color(col)
    return m


RED = (0.8, 0.1, 0.1)
BOARD = _box(0.15, 0.10, 0.02, RED) + _box(0.03, 0.03, 0.01, RED).translate((-0.05, -0.03, 0.02))
BLOCK = _box(0.06, 0.05, 0.02, RED)
GREY = (0.6, 0.6, 0.6)
BOLT = _box(0.018, 0.018, 0.008, GREY).translate((0, 0, 0.05)) + o3d.geometry.TriangleMesh.create_cylinder(
    0.004, 0.05, 40
).translate((0, 0, 0.025)).paint_uniform_color(GREY)
DESK = _box(1.2, 1.2, 0.01, (0.62, 0.5, 0.36)).translate((0, 0, -0.01))


def _pose(x: float, y: float, yaw: float) -> np.ndarray:
    t = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    t[:2, :2] = [[c, -s], [s, c]]
    t[:3, 3] = [x, y, 0.0]
    return t


def _view(az_deg: float, el_deg: float = 45.0, d: float = 0.7) -> np.ndarray:
    az, el = np.radians(az_deg), np.radians(el_deg)
    return look_at(d * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]), (0, 0, 0))


def _scan(bodies: list[Body], az: float, seed: int, el: float = 45.0) -> np.ndarray:
    c = CAM.render(bodies, _view(az, el), seed=seed).world_cloud().reshape(-1, 6)
    return c[np.isfinite(c[:, 0])]


def _template(mesh: o3d.geometry.TriangleMesh, az: float, seed: int) -> np.ndarray:
    c = _scan([Body(mesh)], az, seed)  # the object alone, as extracted from a turntable scan
    return c


@pytest.fixture(scope="module")
def recognizer() -> Recognizer:
    return Recognizer(
        {
            "baseboard": [_template(BOARD, a, i) for i, a in enumerate((-90, 0, 90, 180))],
            "bolt": [_template(BOLT, a, 10 + i) for i, a in enumerate((-90, 90))],
        }
    )


def _centre(rec_templates: np.ndarray, t: np.ndarray) -> np.ndarray:
    return rec_templates[:, :3].mean(0) @ t[:3, :3].T + t[:3, 3]


def test_finds_board_and_bolt_and_rejects_red_blocks(recognizer: Recognizer) -> None:
    pb = _pose(0.02, -0.01, 0.7)
    bodies = [
        Body(DESK), Body(BOARD, pb), Body(BLOCK, _pose(0.14, 0.1, 0.3)),
        Body(BLOCK, _pose(-0.15, 0.08, 1.1)), Body(BOLT, _pose(0.0, -0.15, 0.0)),
    ]
    dets = recognizer.find(_scan(bodies, 200.0, 3, 50.0), viewpoint=_view(200.0, 50.0)[:3, 3])
    names = [d.name for d in dets]
    assert names.count("baseboard") == 1 and names.count("bolt") == 1
    board = next(d for d in dets if d.name == "baseboard")
    tpl_pts = np.asarray(recognizer._templates[board.template].prep.full.points)
    centre = tpl_pts.mean(0) @ board.transform[:3, :3].T + board.transform[:3, 3]
    assert np.linalg.norm(centre[:2] - pb[:2, 3]) < 0.03
    assert all(0.0 <= d.score <= 1.0 for d in dets)
    assert dets == sorted(dets, key=lambda d: -d.score * (0.5 + 0.5 * d.coverage))


def test_returns_empty_list_when_no_known_object(recognizer: Recognizer) -> None:
    bodies = [Body(DESK), Body(BLOCK, _pose(0.0, 0.0, 0.4)), Body(_box(0.05, 0.05, 0.05, (0.1, 0.3, 0.8)), _pose(0.1, 0.05, 0))]
    assert recognizer.find(_scan(bodies, 30.0, 5), viewpoint=_view(30.0)[:3, 3]) == []


def test_finds_several_instances(recognizer: Recognizer) -> None:
    bodies = [Body(DESK), Body(BOLT, _pose(-0.08, 0.0, 0.0)), Body(BOLT, _pose(0.08, 0.02, 0.5))]
    dets = [d for d in recognizer.find(_scan(bodies, -90.0, 7), viewpoint=_view(-90.0)[:3, 3]) if d.name == "bolt"]
    assert len(dets) == 2
    xs = sorted(d.transform[0, 3] for d in dets)
    assert xs[1] - xs[0] > 0.1


def test_rejects_empty_template_dict() -> None:
    with pytest.raises(RecognitionError, match="non-empty"):
        Recognizer({})


@pytest.mark.slow
def test_finds_the_mug_in_the_real_pcl_cloud(reference_dir) -> None:  # type: ignore[no-untyped-def]
    from perception.extraction import extract_objects
    from perception.io import read_cloud

    cloud = read_cloud(reference_dir / "pointclouds" / "table_scene_mug_stereo_textured.pcd")
    mug = max(extract_objects(cloud), key=len)
    dets = Recognizer({"mug": [mug]}).find(cloud)
    assert [d.name for d in dets] == ["mug"]
    assert np.linalg.norm(np.asarray(dets[0].centre) - mug[:, :3].mean(0)) < 0.01
