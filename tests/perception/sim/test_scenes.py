"""Scene generators: seeded, ground truth consistent with the rendered cloud."""

from __future__ import annotations

import numpy as np
import pytest

from domains.catalogue import load_catalogue
from domains.errors import InputError
from perception.clouds import transform_points
from perception.meshes import object_mesh
from perception.sim.camera import RGBDCamera
from perception.sim.scenes import DISTRACTORS, make_scene

CAM = RGBDCamera().scaled(320, 240)


@pytest.fixture(scope="module")
def cat():
    return load_catalogue()


def test_single_scene_truth_pose_puts_the_model_on_the_observed_points(cat) -> None:
    s = make_scene(cat, "baseboard", "single", seed=3, camera=CAM)
    assert s.cloud.shape == (240, 320, 6)
    (obj,) = s.objects
    assert obj.name == "baseboard" and obj.visible_px > 300
    pts = s.cloud[s.frame.labels == 0][:, :3]
    mesh = object_mesh(cat.get("baseboard")).transform(obj.T_cam_obj)
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    d = scene.compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy()
    assert np.median(d) < 0.002  # sensor noise only


def test_occlusion_hides_a_minor_share_of_the_target(cat) -> None:
    for seed in range(3):
        s = make_scene(cat, "baseboard", "occlusion", seed=seed, camera=CAM)
        assert len(s.objects) == 2 and s.objects[1].name != "baseboard"
        assert 0.0 < s.occlusion <= 0.4


def test_clutter_puts_red_look_alikes_next_to_the_board_without_overlap(cat) -> None:
    s = make_scene(cat, "baseboard", "clutter", seed=1, camera=CAM, n_clutter=4)
    names = [p.name for p in s.objects]
    assert names[0] == "baseboard" and sum(n.startswith("red-") for n in names) >= 2
    assert set(s.truth["distractors"]) <= set(DISTRACTORS)  # type: ignore[arg-type]
    centres = np.array([transform_points(np.zeros((1, 3)), p.T_cam_obj)[0] for p in s.objects])
    assert min(np.linalg.norm(centres[i] - centres[j]) for i in range(len(centres)) for j in range(i)) > 0.02


def test_scenes_are_seeded(cat) -> None:
    a = make_scene(cat, "bolt", "clutter", seed=7, camera=CAM.scaled(160, 120))
    b = make_scene(cat, "bolt", "clutter", seed=7, camera=CAM.scaled(160, 120))
    c = make_scene(cat, "bolt", "clutter", seed=8, camera=CAM.scaled(160, 120))
    assert np.array_equal(a.cloud, b.cloud, equal_nan=True)
    assert not np.array_equal(a.cloud, c.cloud, equal_nan=True)


def test_unknown_kind_is_refused(cat) -> None:
    with pytest.raises(InputError, match="known: single, occlusion, clutter"):
        make_scene(cat, "bolt", "crowd")
