"""`pad import-bag` and `pad export-bag` on the command line."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from pad.cli import app
from perception.io import read_cloud
from perception.skeleton import read_skeleton

README = Path(__file__).resolve().parents[2] / "README.md"


def _run(args: list[str]):
    return CliRunner().invoke(app, args)


def test_export_list_and_import_round_trip(small_demo, tmp_path) -> None:
    r = _run(["export-bag", str(small_demo), "--out", str(tmp_path / "d.bag"), "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["ros"] == 1 and doc["topics"]["/camera/depth_registered/points"] == 12  # 10 views + 2 states

    r = _run(["import-bag", str(tmp_path / "d.bag"), "--list"])
    assert r.exit_code == 0, r.output
    lines = r.stdout.splitlines()
    assert lines[0].startswith(f"{tmp_path / 'd.bag'}: ROS 1,") and "5 topics" in lines[0]
    row = next(ln for ln in lines if ln.startswith("/skeleton/joint_states"))
    assert "sensor_msgs/msg/JointState" in row and f" {len(read_skeleton(small_demo))} " in row

    r = _run(["import-bag", str(tmp_path / "d.bag"), "--list", "--json"])
    topics = {t["name"]: t for t in json.loads(r.stdout)["topics"]}
    assert topics["/pad/label"]["type"] == "std_msgs/msg/String" and topics["/pad/label"]["start_s"] == 0.0

    out = tmp_path / "imported"
    r = _run(["import-bag", str(tmp_path / "d.bag"), "--out", str(out), "--rig", str(small_demo / "meta.json"),
              "--no-extract", "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["objects"] == {"baseboard": 4, "bolt": 2, "hammer": 4} and doc["states"] == 2
    np.testing.assert_allclose(read_cloud(out / "states" / "step_2.ply")[:, :3],
                               read_cloud(small_demo / "states" / "step_2.ply")[:, :3], atol=1e-6)


def test_windows_and_joints_on_the_command_line(small_demo, tmp_path) -> None:
    bag = tmp_path / "ros2"
    assert _run(["export-bag", str(small_demo), "--out", str(bag), "--storage", "mcap"]).exit_code == 0
    chan = read_skeleton(small_demo).names[:2]
    listed = json.loads(_run(["import-bag", str(bag), "--list", "--json"]).stdout)
    last = next(t["end_s"] for t in listed["topics"] if t["type"] == "sensor_msgs/msg/PointCloud2")
    # export-bag puts the baseboard's 4 views at 1..4 s, the bolt's 2 at 6, 7 s, the two state models last, 2 s apart
    r = _run(["import-bag", str(bag), "--out", str(tmp_path / "o"), "--rig", str(small_demo / "meta.json"), "--no-extract",
              "--object", "baseboard=0:5", "--object", "bolt=5:8", "--state", f"{last - 2.5}:{last - 1.5}",
              "--state", f"{last - 0.5}:", "--joints", ",".join(chan), "--json"])
    assert r.exit_code == 0, r.output
    doc = json.loads(r.stdout)
    assert doc["objects"] == {"baseboard": 4, "bolt": 2} and doc["channels"] == list(chan) and doc["states"] == 2
    assert doc["topics"]["labels"] is None  # explicit windows: the annotations are not used
    np.testing.assert_allclose(read_skeleton(tmp_path / "o").angles, read_skeleton(small_demo).angles[:, :2])


def test_bad_input_is_one_line_and_exit_2(small_demo, tmp_path) -> None:
    bag = tmp_path / "e.bag"
    assert _run(["export-bag", str(small_demo), "--out", str(bag)]).exit_code == 0
    (tmp_path / "junk.bag").write_text("junk")
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "a.txt").write_text("x")
    rig = str(small_demo / "meta.json")
    cases = [
        (["import-bag", str(tmp_path / "junk.bag"), "--list"], "not a readable ROS bag"),
        (["import-bag", str(tmp_path / "nope.bag"), "--list"], "no such bag"),
        (["import-bag", str(bag), "--rig", rig], "--out DIR is needed"),
        (["import-bag", str(bag), "--out", str(tmp_path / "o1")], "--rig FILE.json (camera.T_cam_turntable) or --tf"),
        (["import-bag", str(bag), "--out", str(tmp_path / "o7"), "--tf", "camera"], "expected CAMERA_FRAME:TURNTABLE_FRAME"),
        (["import-bag", str(bag), "--out", str(tmp_path / "o8"), "--tf", "camera:turntable"], "does not connect 'camera' to 'turntable'"),
        (["import-bag", str(bag), "--out", str(tmp_path / "o2"), "--rig", str(tmp_path / "mine" / "a.txt")], "not a readable JSON rig"),
        (["import-bag", str(bag), "--out", str(tmp_path / "o3"), "--rig", rig, "--scans", "/missing"], "no topic '/missing'"),
        (["import-bag", str(bag), "--out", str(tmp_path / "o4"), "--rig", rig, "--object", "bolt"], "expected ID="),
        (["import-bag", str(bag), "--out", str(tmp_path / "o5"), "--rig", rig, "--joints", "elbow"], "no skeleton sample with joints elbow"),
        (["import-bag", str(bag), "--out", str(tmp_path / "mine"), "--rig", rig], "not written by pad import-bag"),
        (["import-bag", str(bag), "--out", str(tmp_path / "o6"), "--rig", rig, "--clock", "wall"], "unknown clock 'wall'"),
        (["export-bag", str(small_demo), "--out", str(bag)], "never overwritten"),
        (["export-bag", str(tmp_path / "mine"), "--out", str(tmp_path / "x.bag")], "not a demonstration folder"),
        (["export-bag", str(small_demo), "--out", str(tmp_path / "x2.bag"), "--ros", "2"], "a ROS 2 bag is a folder"),
    ]
    for args, msg in cases:
        r = _run(args)
        assert r.exit_code == 2, (args, r.output)
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("pad: error: ") and msg in lines[0], (args, lines)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.bag", "junk.bag", "mine"]
    assert [p.name for p in (tmp_path / "mine").iterdir()] == ["a.txt"]


def _readme_bag_lines() -> list[str]:
    """The README's `pad export-bag` / `pad import-bag` lines, in order."""
    out = []
    for block in re.findall(r"```bash\n(.*?)```", README.read_text(encoding="utf-8"), flags=re.S):
        for line in block.splitlines():
            line = line.split("#", 1)[0].strip()
            if re.match(r"^\.venv/bin/pad (import|export)-bag ", line):
                out.append(line)
    return out


def test_readme_bag_commands_run_on_a_small_demonstration(small_demo, tmp_path, monkeypatch) -> None:
    """The README's lines, run in order on the tour's `$OUT/demo` (here the small one)."""
    lines = _readme_bag_lines()
    assert len(lines) >= 3 and any("--list" in ln for ln in lines)
    (tmp_path / "demo").symlink_to(small_demo)
    monkeypatch.chdir(tmp_path)
    for line in lines:
        r = _run(shlex.split(line.replace("$OUT/", f"{tmp_path}/"))[1:])
        assert r.exit_code == 0, (line, r.output)


@pytest.mark.slow
def test_pad_learn_reads_the_imported_folder_as_the_original(small_demo, tmp_path) -> None:
    bag = tmp_path / "l.bag"
    assert _run(["export-bag", str(small_demo), "--out", str(bag)]).exit_code == 0
    r = _run(["import-bag", str(bag), "--out", str(tmp_path / "imp"), "--rig", str(small_demo / "meta.json")])
    assert r.exit_code == 0, r.output
    steps = []
    for folder in (small_demo, tmp_path / "imp"):
        r = _run(["learn", str(folder), "--out", str(tmp_path / f"learned-{folder.name}"), "--json"])
        assert r.exit_code == 0, r.output
        doc = json.loads(r.stdout.strip().splitlines()[-1])
        steps.append([(s["action"], s["part"], s["reference"], s["tool"]) for s in doc["demonstrations"][0]["steps"]])
    assert steps[0] == steps[1] == [("inserting", "bolt", "baseboard", None), ("hammering", "bolt", "baseboard", "hammer")]
