"""Perception on real scans (perception.realscans): the partial-view registration protocol on
real Kinect objects and the YCB scan, no detection in noise or in real scenes without a
catalogue object, real objects found again. The reference data come through `reference_dir`."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import open3d as o3d
import pytest
from scipy.spatial import cKDTree

from domains.se3 import rotation_angle
from perception import realscans
from perception.recognition import Recognizer
from perception.registration import register
from perception.support import above_support


@pytest.fixture(scope="module")
def mosd(reference_dir: Path) -> dict[str, realscans.LabelledScene]:
    return realscans.mosd_scenes(reference_dir / "pointclouds" / "mOSD")


def _case(scenes: dict[str, realscans.LabelledScene], name: str, seed: int) -> realscans.PartialCase:
    scene, label = name.split(":")
    return realscans.partial_view(scenes[scene].object(int(label)).points, seed, name)


def test_the_protocol_cuts_adds_noise_and_clutter_and_moves() -> None:
    rng = np.random.default_rng(0)
    model = rng.normal(size=(5000, 3))
    model *= 0.1 / np.linalg.norm(model, axis=1, keepdims=True)  # a sphere's surface, 0.2 m wide
    case = realscans.partial_view(model, 3)
    kept = round(realscans.KEEP * len(model))
    assert abs(len(case.target) - round(kept * (1 + realscans.OUTLIERS))) <= 2
    back = (case.target - case.truth[:3, 3]) @ case.truth[:3, :3]
    on_sphere = np.abs(np.linalg.norm(back, axis=1) - 0.1) < 4 * realscans.NOISE * realscans.size(model)
    assert 0.88 < on_sphere.mean() < 0.95  # the tenth of clutter lies off the surface
    assert realscans.success(case.truth, case)
    turned = case.truth.copy()
    turned[:3, :3] = turned[:3, :3] @ o3d.geometry.get_rotation_matrix_from_xyz((0.0, 0.0, math.radians(3.0)))
    assert not realscans.success(turned, case)


@pytest.mark.parametrize(
    "name,seed",
    [
        ("learn1:2", 2),  # a box seen face on: one printed face and a strip of another
        ("learn25:3", 11),  # a box lying flat: its top and one edge
        ("learn26:2", 12),  # the same box standing: a near half-turn explains the shape as well
        ("learn33:4", 18),  # a white bowl: no print, the turn about its axis by the scan alone
    ],
)
def test_registers_real_partial_views(mosd: dict[str, realscans.LabelledScene], name: str, seed: int) -> None:
    case = _case(mosd, name, seed)
    res = register(case.model, case.target, seed=case.seed)
    err_r, err_t = realscans.pose_errors(res.transform, case)
    assert err_r < realscans.MAX_ROTATION_DEG and err_t < realscans.MAX_TRANSLATION, (err_r, err_t)
    assert 0.5 < res.score <= 1.0
    assert all(a.score < res.score + 1e-9 or res.ambiguous for a in res.alternatives)


def test_registration_is_deterministic_for_a_seed(mosd: dict[str, realscans.LabelledScene]) -> None:
    case = _case(mosd, "learn2:3", 9)
    a = register(case.model, case.target, seed=4)
    b = register(case.model, case.target, seed=4)
    assert np.array_equal(a.transform, b.transform) and a.score == b.score


def test_the_bottle_turned_about_its_axis_is_reported_as_ambiguous(reference_dir: Path) -> None:
    mesh = o3d.io.read_triangle_mesh(
        str(reference_dir / "meshes" / "YcbMustardBottle" / "textured_simple_reoriented.obj")
    )
    o3d.utility.random.seed(0)
    model = np.asarray(mesh.sample_points_uniformly(20000).points)
    case = realscans.partial_view(model, 30, "ycb")
    res = register(case.model, case.target, seed=case.seed)
    assert realscans.success(res.transform, case)
    # The bottle turned end for end about its axis explains the cut view nearly as well: an
    # alternative within AMBIGUITY of the winner, which the residuals (the nozzle) decide.
    assert res.ambiguous
    turned = res.alternatives[0].transform
    assert math.degrees(rotation_angle(turned[:3, :3].T @ res.transform[:3, :3])) > 150.0


@pytest.fixture(scope="module")
def catalogue_templates() -> dict[str, list[np.ndarray]]:
    """Catalogue objects as templates sampled from their meshes (no rendering: fast)."""
    from domains.catalogue import load_catalogue
    from perception.meshes import object_mesh

    cat = load_catalogue()
    o3d.utility.random.seed(0)
    out = {}
    for obj in ("nut", "bolt", "wrench", "hammer", "baseboard", "drill"):
        mesh = object_mesh(cat.get(obj))
        pcd = mesh.sample_points_uniformly(4000)
        out[obj] = [np.hstack([np.asarray(pcd.points), np.asarray(pcd.colors)])]
    return out


@pytest.mark.parametrize("name", sorted(realscans.noise_clouds(0)))
def test_no_detection_in_noise(catalogue_templates: dict[str, list[np.ndarray]], name: str) -> None:
    cloud = realscans.noise_clouds(0)[name]
    assert Recognizer(catalogue_templates, seed=0).find(cloud) == []


@pytest.mark.slow
def test_no_detection_in_real_scenes_without_catalogue_objects(
    catalogue_templates: dict[str, list[np.ndarray]], mosd: dict[str, realscans.LabelledScene]
) -> None:
    rec = Recognizer(catalogue_templates, seed=0)
    for name in ("learn25", "learn26", "learn35"):  # a wrench was seen on the first two
        assert rec.find(mosd[name].points) == [], name


def test_a_box_is_found_back_in_its_cluttered_scene(mosd: dict[str, realscans.LabelledScene]) -> None:
    name, label = realscans.MOSD_BOXES[0]
    tpl, truth = realscans.box_case(mosd[name], label, 0)
    dets = Recognizer({"box": [tpl]}, seed=0).find(mosd[name].points)
    assert dets and dets[0].name == "box"
    t = dets[0].transform
    c = tpl[:, :3].mean(axis=0)
    assert math.degrees(rotation_angle(t[:3, :3].T @ truth[:3, :3])) < 3.0
    assert np.linalg.norm(t[:3, :3] @ c + t[:3, 3] - truth[:3, :3] @ c - truth[:3, 3]) < 0.01
    assert 0.8 < dets[0].score <= 1.0


@pytest.mark.slow
def test_the_same_tin_is_found_in_another_scene(mosd: dict[str, realscans.LabelledScene]) -> None:
    tpl = mosd["learn33"].object(2).points
    obj = mosd["learn35"].object(3).points[:, :3]
    dets = Recognizer({"tin": [tpl]}, seed=0).find(mosd["learn35"].points)
    assert dets
    moved = tpl[:, :3] @ dets[0].transform[:3, :3].T + dets[0].transform[:3, 3]
    assert (cKDTree(obj).query(moved, distance_upper_bound=0.01)[0] < 0.01).mean() > 0.5


@pytest.mark.parametrize("scene", ["learn33", "learn36"])
def test_a_tin_lid_is_no_support_surface(mosd: dict[str, realscans.LabelledScene], scene: str) -> None:
    """A biscuit tin's lid is flat and wide, parallel to the table, like a turntable's top; taken
    as a second support it dropped the tin and most of what stood beside it. Every object of
    the scene keeps at least 80 % of its points above the table."""
    sc = mosd[scene]
    keep, _ = above_support(sc.points[:, :3], 0, viewpoint=np.zeros(3))
    kept = {label: float(keep[sc.objects == label].mean()) for label in sc.labels}
    assert min(kept.values()) > 0.8, kept


def test_a_wrench_scanned_from_4_views_is_not_found_on_a_box_face(mosd: dict[str, realscans.LabelledScene]) -> None:
    # The fused 4-view wrench (as `pad scan --views 4` makes it) is a flat strip of ~150
    # points: it fits the face of a box lying flat completely, but the face goes on around it.
    from domains.catalogue import load_catalogue
    from perception.meshes import object_mesh, resting_pose
    from perception.sim.camera import Body
    from perception.sim.demonstration import shininess
    from perception.sim.turntable import Turntable, scan_model

    spec = load_catalogue().get("wrench")
    body = Body(object_mesh(spec), resting_pose(spec), spec.id, shininess(spec))
    model, _, _ = scan_model(Turntable().scanning(), [body], 4, seed=0, refine_icp=True)
    rec = Recognizer({"wrench": [model]}, seed=0)
    for name in ("learn25", "learn26"):
        assert rec.find(mosd[name].points) == [], name
