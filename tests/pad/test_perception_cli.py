"""`pad register` and `pad recognize` on small PLY files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import open3d as o3d
from typer.testing import CliRunner

from pad.cli import app
from perception.io import write_cloud


def _bracket() -> np.ndarray:
    a = o3d.geometry.TriangleMesh.create_box(0.12, 0.03, 0.02)
    b = o3d.geometry.TriangleMesh.create_box(0.03, 0.08, 0.02)
    return np.asarray((a + b).sample_points_uniformly(3000).points)


def test_register_prints_transform_and_exits_zero(tmp_path: Path) -> None:
    src = _bracket()
    t = np.eye(4)
    t[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    t[:3, 3] = [0.05, 0.0, 0.02]
    write_cloud(tmp_path / "s.ply", src)
    write_cloud(tmp_path / "t.ply", src @ t[:3, :3].T + t[:3, 3])
    res = CliRunner().invoke(app, ["register", str(tmp_path / "s.ply"), str(tmp_path / "t.ply"), "--json"])
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert np.allclose(np.asarray(out["transform"]), t, atol=2e-3)
    assert abs(out["euler_deg"][2] - 90.0) < 1.0 and out["confident"]


def test_register_exits_2_on_missing_file(tmp_path: Path) -> None:
    res = CliRunner().invoke(app, ["register", str(tmp_path / "nope.ply"), str(tmp_path / "nope.ply")])
    assert res.exit_code == 2


def test_recognize_exits_1_when_nothing_found(tmp_path: Path) -> None:
    (tmp_path / "tpl").mkdir()
    write_cloud(tmp_path / "tpl" / "bracket.ply", _bracket())
    sphere = np.asarray(o3d.geometry.TriangleMesh.create_sphere(0.04).sample_points_uniformly(3000).points)
    write_cloud(tmp_path / "scene.ply", sphere)
    res = CliRunner().invoke(app, ["recognize", str(tmp_path / "scene.ply"), "--templates", str(tmp_path / "tpl"), "--json"])
    assert res.exit_code == 1, res.output
    assert json.loads(res.stdout)["detections"] == []


def test_register_with_an_absurd_voxel_exits_2_with_one_line(tmp_path: Path) -> None:
    write_cloud(tmp_path / "s.ply", _bracket())
    res = CliRunner().invoke(app, ["register", str(tmp_path / "s.ply"), str(tmp_path / "s.ply"), "--voxel", "1e-12"])
    assert res.exit_code == 2, res.output
    assert "too many" in res.output and "Traceback" not in res.output


def test_recognize_prints_the_centre_in_the_scene_and_the_rotation(tmp_path: Path) -> None:
    (tmp_path / "tpl").mkdir()
    tpl = _bracket()
    write_cloud(tmp_path / "tpl" / "bracket.ply", tpl)
    t = np.eye(4)
    t[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    t[:3, 3] = [0.2, -0.1, 0.8]
    scene = tpl @ t[:3, :3].T + t[:3, 3]
    write_cloud(tmp_path / "scene.ply", scene)
    res = CliRunner().invoke(app, ["recognize", str(tmp_path / "scene.ply"), "--templates", str(tmp_path / "tpl")])
    assert res.exit_code == 0, res.output
    line = next(x for x in res.stdout.splitlines() if x.startswith("bracket"))
    words = line.replace("\t", " ").split()
    centre = np.array([float(v) for v in words[words.index("centre") + 1:][:3]]) / 1000.0
    # The object's centre lies inside the scene cloud; the transform's translation does not.
    assert np.linalg.norm(centre - scene.mean(axis=0)) < 0.01
    assert np.linalg.norm(t[:3, 3] - scene.mean(axis=0)) > 0.03
    assert "rotation" in line and "confidence" in line


def test_recognize_finds_nothing_in_a_noise_cube(tmp_path: Path) -> None:
    (tmp_path / "tpl").mkdir()
    write_cloud(tmp_path / "tpl" / "bracket.ply", _bracket())
    rng = np.random.default_rng(0)
    write_cloud(tmp_path / "scene.ply", np.array([0.0, 0.0, 0.7]) + rng.uniform(-0.025, 0.025, size=(20000, 3)))
    res = CliRunner().invoke(app, ["recognize", str(tmp_path / "scene.ply"), "--templates", str(tmp_path / "tpl")])
    assert res.exit_code == 1, res.output
    assert "no object found" in res.stdout


def test_recognize_checks_its_output_path_first(tmp_path: Path) -> None:
    (tmp_path / "tpl").mkdir()
    res = CliRunner().invoke(
        app, ["recognize", str(tmp_path / "nope.ply"), "--templates", str(tmp_path / "tpl"), "-o", str(tmp_path)]
    )
    assert res.exit_code == 2 and "--out" in res.output and "Traceback" not in res.output
