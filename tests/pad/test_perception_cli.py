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
