"""Registration and recognition on the shared real data (YCB mustard bottle mesh, stereo table scene).

Partial views are cut from the real mesh by hidden-point removal and given sensor noise and
outliers; the recogniser's scene is the real stereo cloud with a bottle view standing on its
table (placed clear of the mug). Skipped when the reference data are absent.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

YELLOW = (0.9, 0.75, 0.1)


def _bottle(reference_dir: Path) -> np.ndarray:
    mesh = o3d.io.read_triangle_mesh(
        str(reference_dir / "meshes" / "YcbMustardBottle" / "textured_simple_reoriented.obj")
    )
    o3d.utility.random.seed(1)
    return np.asarray(mesh.sample_points_uniformly(12000).points)


def _visible(pts: np.ndarray, eye: np.ndarray) -> np.ndarray:
    _, idx = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts)).hidden_point_removal(eye, 100.0)
    return np.asarray(idx)


def test_register_finds_a_noisy_partial_view_of_the_real_mesh_from_any_pose(reference_dir: Path) -> None:
    from perception.registration import register

    full = _bottle(reference_dir)
    rng = np.random.default_rng(0)
    for k in range(3):
        eye = rng.normal(size=3)
        idx = _visible(full, eye / np.linalg.norm(eye) * 0.6)
        view = full[idx] + rng.normal(scale=0.001, size=(len(idx), 3))
        view = np.vstack([view, rng.uniform(full.min(0), full.max(0), size=(len(view) // 10, 3))])
        r = Rotation.random(random_state=k).as_matrix()
        t = rng.uniform(-0.2, 0.2, 3)
        reg = register(view, full @ r.T + t, seed=k)
        err = np.degrees(Rotation.from_matrix(reg.transform[:3, :3] @ r.T).magnitude())
        c = full[idx].mean(0)
        shift = np.linalg.norm(reg.transform[:3, :3] @ c + reg.transform[:3, 3] - (r @ c + t))
        assert err < 3.0 and shift < 0.005, (k, err, shift)


def test_recognizer_finds_the_bottle_on_the_real_table_and_nothing_in_the_plain_scene(
    reference_dir: Path,
) -> None:
    from perception.clouds import as_points
    from perception.io import read_cloud
    from perception.recognition import Recognizer

    xyz, rgb = as_points(read_cloud(reference_dir / "pointclouds" / "table_scene_mug_stereo_textured.pcd"))
    assert rgb is not None
    full = _bottle(reference_dir)
    colour = np.tile(YELLOW, (len(full), 1))
    c = full.mean(0)
    templates = []
    for a in np.linspace(0.0, 2.0 * np.pi, 4, endpoint=False):
        idx = _visible(full, c + 0.6 * np.array([np.cos(a), np.sin(a), 0.5]))
        templates.append(np.hstack([full[idx], colour[idx]]))
    rec = Recognizer({"mustard": templates}, seed=0)
    assert rec.find(np.hstack([xyz, rgb])) == []

    plane, inl = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz)).segment_plane(0.01, 3, 500)
    n = np.asarray(plane[:3]) / np.linalg.norm(plane[:3])
    centre = np.median(xyz[inl], axis=0)
    if n @ centre > 0:  # the normal towards the camera (at the origin)
        n = -n
    above = xyz[(xyz - centre) @ n > 0.008]
    rng = np.random.default_rng(3)
    found = 0
    for spot in ((0.16, 0.0), (-0.07, 0.11)):  # scene x, y near the table; clear of the mug
        r = Rotation.align_vectors([n], [[0.0, 0.0, 1.0]])[0].as_matrix()
        r = r @ Rotation.from_euler("z", rng.uniform(0, 360), degrees=True).as_matrix()
        p = centre + np.array([spot[0] - centre[0], spot[1] - centre[1], 0.0])
        p -= ((p - centre) @ n) * n  # onto the table plane
        placed = (full - [c[0], c[1], full[:, 2].min()]) @ r.T + p
        assert cKDTree(above).query(placed[::20], k=1)[0].min() > 0.01, "placed into the mug"
        idx = _visible(placed, np.zeros(3))
        bottle = placed[idx] + rng.normal(scale=0.002, size=(len(idx), 3))
        scene = np.vstack([np.hstack([xyz, rgb]), np.hstack([bottle, colour[idx]])])
        dets = rec.find(scene)
        hit = [d for d in dets if d.name == "mustard" and np.linalg.norm(np.asarray(d.centre) - bottle.mean(0)) < 0.03]
        found += bool(hit)
        assert len(dets) == len(hit), [d.name for d in dets]
    assert found == 2
