"""Demonstration folders from the simulated rig, and `pad scan` / `pad demonstrate`."""

from __future__ import annotations

import json

import numpy as np
import pytest
from typer.testing import CliRunner

from domains.errors import CloudError, InputError
from pad.cli import app
from perception.io import read_cloud
from perception.sim.camera import RGBDCamera
from perception.sim.demonstration import DemoOptions, scenario_script, write_demonstration
from perception.skeleton import read_skeleton

SMALL = DemoOptions(part_views=2, state_views=4, camera=RGBDCamera().scaled(320, 240))


@pytest.fixture(scope="module")
def mini(tmp_path_factory):
    """A two-step scenario (insert, hammer the bolt) cut from the paper's script."""
    d = tmp_path_factory.mktemp("scen")
    data = scenario_script("paper").to_json()
    data["steps"] = data["steps"][:2]
    data["objects"] = {"baseboard": "part", "bolt": "part", "hammer": "tool"}
    (d / "mini.json").write_text(json.dumps(data))
    out = d / "demo"
    res = write_demonstration(out, scenario=d / "mini.json", subject=1, seed=3, options=SMALL)
    return res, out


def test_folder_has_the_contract_layout(mini) -> None:
    res, out = mini
    assert res.objects == ("baseboard", "bolt", "hammer") and res.steps == 2
    meta = json.loads((out / "meta.json").read_text())
    assert meta["rate_hz"] == 20.0
    assert meta["camera"]["intrinsics"]["width"] == 320 and len(meta["turntable"]["markers"]) == 6
    assert np.asarray(meta["camera"]["T_cam_turntable"]).shape == (4, 4)
    for oid in res.objects:
        files = sorted((out / "turntable" / oid).glob("*.ply"))
        assert len(files) >= 2 and all(len(read_cloud(f)) > 20 for f in files), oid
    assert len(list((out / "turntable" / "baseboard").glob("*.ply"))) == 4  # asymmetric: 4 templates
    stream = read_skeleton(out / "skeleton.npz")
    assert stream.angles.shape[0] == res.samples and stream.angles.shape[1] == len(stream.names)
    assert sorted(p.name for p in (out / "states").iterdir()) == ["step_1.ply", "step_2.ply"]
    truth = json.loads((out / "truth.json").read_text())
    assert [s["action"] for s in truth["segments"]] == ["inserting", "hammering"]
    assert np.allclose(truth["steps"][1]["state"], scenario_script("paper").steps[1].state.matrix)


def test_scans_on_worker_processes_write_the_same_folder_byte_for_byte(mini, tmp_path) -> None:
    from pad.runner import worker_pool

    res, out = mini
    scenario = out.parent / "mini.json"
    with worker_pool(2) as pool:
        write_demonstration(tmp_path / "demo", scenario=scenario, subject=1, seed=3, options=SMALL, pool=pool)
    files = sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(tmp_path / "demo") for p in (tmp_path / "demo").rglob("*") if p.is_file())
    assert len(files) > 10
    for rel in files:
        assert (out / rel).read_bytes() == (tmp_path / "demo" / rel).read_bytes(), rel


def test_state_models_show_the_bolt_34_mm_deeper_after_hammering(mini) -> None:
    _, out = mini
    top = 0.045  # the board's top face in the turntable frame (it rests on its 45 mm height)
    z1 = read_cloud(out / "states" / "step_1.ply")[:, 2]
    z2 = read_cloud(out / "states" / "step_2.ply")[:, 2]
    # inserted: head top 44 mm above the bolt frame = board top; hammered: 34 mm lower
    assert np.percentile(z1, 99.9) == pytest.approx(top + 0.044, abs=0.004)
    assert np.percentile(z2, 99.9) == pytest.approx(top + 0.010, abs=0.004)


def test_refuses_to_write_into_a_non_empty_folder_or_unknown_scenario(tmp_path) -> None:
    (tmp_path / "keep.txt").write_text("user data")
    with pytest.raises(InputError, match="not an empty folder"):
        write_demonstration(tmp_path, options=SMALL)
    assert (tmp_path / "keep.txt").read_text() == "user data"
    with pytest.raises(InputError, match="known: paper"):
        write_demonstration(tmp_path / "new", scenario="nope", options=SMALL)


def test_pad_scan_writes_a_model_and_reports_json(tmp_path) -> None:
    out = tmp_path / "nut.ply"
    r = CliRunner().invoke(app, ["scan", "nut", "-o", str(out), "--views", "3", "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout.strip().splitlines()[-1])
    assert doc["object"] == "nut" and doc["points"] == len(read_cloud(out)) > 50
    model = read_cloud(out)
    assert np.percentile(model[:, 2], 99) == pytest.approx(0.012, abs=0.004)  # 12 mm tall nut


def test_pad_scan_and_demonstrate_bad_input_exit_2(tmp_path) -> None:
    r = CliRunner().invoke(app, ["scan", "spanner", "-o", str(tmp_path / "x.ply")])
    assert r.exit_code == 2 and "known:" in r.output
    (tmp_path / "d").mkdir()
    (tmp_path / "d" / "f").write_text("x")
    r = CliRunner().invoke(app, ["demonstrate", "--out", str(tmp_path / "d")])
    assert r.exit_code == 2


def test_part_models_fuse_from_the_folder_onto_the_catalogue_geometry(mini) -> None:
    import open3d as o3d

    from domains.catalogue import load_catalogue
    from perception.meshes import object_mesh, resting_pose
    from perception.modelling import fuse_demo_views

    _, out = mini
    spec = load_catalogue().get("baseboard")
    model = fuse_demo_views(out, "baseboard")
    mesh = object_mesh(spec)
    mesh.transform(resting_pose(spec))  # the placement recorded in meta.json
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(mesh))
    d = scene.compute_distance(o3d.core.Tensor(model[:, :3].astype(np.float32))).numpy()
    assert np.median(d) < 0.0015
    meta = json.loads((out / "meta.json").read_text())
    assert np.allclose(meta["placements"]["baseboard"], resting_pose(spec))
    with pytest.raises(CloudError, match="known: baseboard, bolt, hammer"):
        fuse_demo_views(out, "drill")


def test_same_seed_writes_the_same_folder(mini, tmp_path) -> None:
    _, out = mini
    again = tmp_path / "again"
    write_demonstration(again, scenario=out.parent / "mini.json", subject=1, seed=3, options=SMALL)
    for rel in ("states/step_2.ply", "turntable/bolt/view_00.ply", "truth.json"):
        assert (again / rel).read_bytes() == (out / rel).read_bytes(), rel
    assert np.array_equal(read_skeleton(again / "skeleton.npz").angles, read_skeleton(out / "skeleton.npz").angles)
