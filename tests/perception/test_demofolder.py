"""The demonstration-folder format (perception.demofolder): round trips, validation, the folder writer."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from domains.errors import DemoFolderError, DemoVersionError, InputError
from pad.cli import app
from perception import demofolder as df


@pytest.fixture
def demo(small_demo, tmp_path) -> Path:
    """A writable copy of the small simulated folder."""
    return Path(shutil.copytree(small_demo, tmp_path / "demo"))


def _edit_meta(root: Path, change) -> None:
    meta = json.loads((root / "meta.json").read_text())
    change(meta)
    (root / "meta.json").write_text(json.dumps(meta))


def test_meta_and_truth_read_and_write_back_byte_for_byte(small_demo, tmp_path) -> None:
    meta, truth = df.read_meta(small_demo), df.read_truth(small_demo)
    df.write_meta(tmp_path, meta)
    df.write_truth(tmp_path, truth)
    assert (tmp_path / "meta.json").read_bytes() == (small_demo / "meta.json").read_bytes()
    assert (tmp_path / "truth.json").read_bytes() == (small_demo / "truth.json").read_bytes()
    assert meta.format == df.FORMAT and meta.simulated is True and meta.camera.intrinsics is not None
    assert meta.camera.T_cam_turntable.shape == (4, 4) and len(meta.turntable.markers) == 6
    assert [s.step for s in meta.states] == [1, 2] and meta.skeleton.file == "skeleton.npz"
    assert [s.action for s in truth.steps] == ["inserting", "hammering"]


def test_a_folder_is_validated_without_loading_clouds_and_loads_on_demand(small_demo) -> None:
    folder = df.read_folder(small_demo)
    assert folder.objects == ("baseboard", "bolt", "hammer")
    assert [p.name for p in folder.state_files] == ["step_1.ply", "step_2.ply"]
    views = folder.load_views("bolt")
    assert len(views) == len(folder.views("bolt")) == 2 and views[0].shape[1] == 6
    assert len(folder.load_states()) == 2 and folder.load_skeleton().names == folder.meta.skeleton.channels


@pytest.mark.parametrize(
    "change, error, match",
    [
        (lambda m: m.update(format="pad.demonstration/2"), DemoVersionError, "pad.demonstration/2 is not read by this PAD"),
        (lambda m: m.update(format="pad.plan/1"), DemoFolderError, "is not a demonstration folder's"),
        (lambda m: m["camera"].pop("T_cam_turntable"), DemoFolderError, "needs camera.T_cam_turntable"),
        (lambda m: m["camera"].update(T_cam_turntable=[[1, 0, 0, float("nan")]] * 4), DemoFolderError, "finite 4x4"),
        (lambda m: m["camera"]["intrinsics"].update(fx=-1), DemoFolderError, "camera.intrinsics need positive fx"),
        (lambda m: m["views"]["bolt"][0].pop("angle_rad"), DemoFolderError, "views.bolt entries need file and angle_rad"),
        (lambda m: m["views"]["bolt"][0].update(angle_rad="north"), DemoFolderError, "angle_rad must be a finite number"),
        (lambda m: m["views"]["bolt"][0].update(frame="turntable"), DemoFolderError, "views are camera-frame scans"),
        (lambda m: m["views"]["bolt"][0].update(file="../elsewhere.ply"), DemoFolderError, "must be a path inside the folder"),
        (lambda m: m["views"].update(hammer=[]), DemoFolderError, "views.hammer must list the scans"),
        (lambda m: m["placements"].update(bolt=[1, 2, 3]), DemoFolderError, "placements.bolt must be a finite 4x4"),
        (lambda m: m["states"].pop(), DemoFolderError, "states lists 1 models; states/ holds 2"),
        (lambda m: m["states"][1].update(step=3), DemoFolderError, r"states\[1\].step must be 2"),
        (lambda m: m["skeleton"].update(file="joints.bin"), DemoFolderError, "skeleton.file must be skeleton.npz or"),
        (lambda m: m.update(simulated="yes"), DemoFolderError, "simulated must be true or false"),
    ],
)
def test_malformed_meta_is_one_line_naming_the_file_and_the_field(demo, change, error, match) -> None:
    _edit_meta(demo, change)
    with pytest.raises(error, match=match) as info:
        df.read_folder(demo)
    assert isinstance(info.value, InputError) and info.value.exit_code == 2
    message = str(info.value)
    assert "\n" not in message and message.startswith(str(demo / "meta.json") + ": ")


@pytest.mark.parametrize(
    "breakage, match",
    [
        (lambda r: (r / "meta.json").unlink(), "meta.json: missing; not a demonstration folder"),
        (lambda r: (r / "meta.json").write_text("{"), "meta.json: not valid JSON"),
        (lambda r: (r / "turntable" / "bolt" / "view_01.ply").unlink(), "view_01.ply: missing"),
        (lambda r: shutil.rmtree(r / "turntable"), "turntable: missing"),
        (lambda r: (r / "skeleton.npz").unlink(), "missing skeleton.npz"),
        (lambda r: (r / "states" / "step_1.ply").unlink(), "step_1.ply is missing"),
        (lambda r: (r / "turntable" / "drill").mkdir(), "no views .*lists none for 'drill'"),
    ],
)
def test_missing_or_broken_files_are_named(demo, breakage, match) -> None:
    breakage(demo)
    with pytest.raises(DemoFolderError, match=match):
        df.read_folder(demo)


def test_hand_written_folders_need_only_the_calibration(demo) -> None:
    # no format, no rig description, no states list: read as pad.demonstration/1
    _edit_meta(demo, lambda m: [m.pop(k) for k in ("format", "simulated", "rate_hz", "turntable", "skeleton", "states")])
    folder = df.read_folder(demo)
    assert folder.meta.format == df.FORMAT and not folder.meta.simulated and len(folder.state_files) == 2
    assert folder.skeleton_file.name == "skeleton.npz"
    # views meta.json does not list: the folder's files in name order over one turn from 0
    (demo / "turntable" / "hammer" / "view_00.ply").rename(demo / "turntable" / "hammer" / "z.ply")
    _edit_meta(demo, lambda m: m["views"].pop("hammer"))
    views = df.read_folder(demo).views("hammer")
    assert [v.file for v in views] == [f"turntable/hammer/view_0{k}.ply" for k in (1, 2, 3)] + ["turntable/hammer/z.ply"]
    assert [v.angle_rad for v in views] == pytest.approx([0.0, np.pi / 2, np.pi, 1.5 * np.pi])


def test_building_renames_a_valid_folder_into_place_and_leaves_nothing_on_failure(small_demo, tmp_path) -> None:
    out = tmp_path / "out"
    with pytest.raises(DemoFolderError, match="turntable: missing"):
        with df.building(out) as tmp:
            df.write_meta(tmp, df.DemoMeta(camera=df.RigCamera(np.eye(4)), views={}))
    with pytest.raises(RuntimeError):
        with df.building(out) as tmp:
            raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []  # no target, no hidden sibling
    with df.building(out) as tmp:
        shutil.copytree(small_demo, tmp, dirs_exist_ok=True)
    assert df.read_folder(out).objects == ("baseboard", "bolt", "hammer")
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_pad_learn_and_export_bag_refuse_a_newer_format_with_one_line(demo, tmp_path) -> None:
    _edit_meta(demo, lambda m: m.update(format="pad.demonstration/7"))
    for args in (["learn", str(demo), "--out", str(tmp_path / "o")], ["export-bag", str(demo), "--out", str(tmp_path / "x.bag")]):
        r = CliRunner().invoke(app, args)
        assert r.exit_code == 2, r.output
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and "pad.demonstration/7 is not read by this PAD" in lines[0], lines
    assert not (tmp_path / "o").exists() and not (tmp_path / "x.bag").exists()
