"""ROS 1 / ROS 2 bags -> demonstration folders (perception.bags), on bags written here with rosbags' writers."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import StoragePlugin
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore
from scipy.spatial import cKDTree

from domains.errors import BagError, InputError
from learning.induce import read_demo_folder
from perception import bags
from perception.io import read_cloud
from perception.sim.camera import Body, RGBDCamera
from perception.sim.turntable import Turntable, object_views
from perception.skeleton import read_skeleton

T0 = 1_700_000_000 * 10**9  # a realistic epoch for the bags' first message (ns)
SEC = 10**9


# ------------------------------------------------------------------ writing bags (test side)


def _store(ros: int):
    return get_typestore(Stores.ROS1_NOETIC if ros == 1 else Stores.ROS2_HUMBLE)


def _header(store, ros: int, ns: int, frame: str):
    stamp = store.types["builtin_interfaces/msg/Time"](sec=ns // SEC, nanosec=ns % SEC)
    H = store.types["std_msgs/msg/Header"]
    return H(seq=0, stamp=stamp, frame_id=frame) if ros == 1 else H(stamp=stamp, frame_id=frame)


def _cloud_msg(store, ros: int, ns: int, cloud: np.ndarray, frame: str = "camera_depth_optical_frame",
               rgb_type: str = "float", organised_shape: tuple[int, int] | None = None):
    """PointCloud2 as PCL's XYZRGB: x y z, 4 padding bytes, rgb at 16, 32-byte points, padded rows."""
    pts = np.asarray(cloud, dtype=float).reshape(-1, cloud.shape[-1])
    h, w = organised_shape or (1, len(pts))
    rec = np.zeros((h, w), dtype=np.dtype({"names": ["x", "y", "z", "rgb"], "formats": ["<f4", "<f4", "<f4", "<u4"],
                                           "offsets": [0, 4, 8, 16], "itemsize": 32}))
    rec["x"], rec["y"], rec["z"] = (pts[:, i].reshape(h, w) for i in range(3))
    c = np.clip(np.round(np.nan_to_num(pts[:, 3:6]) * 255), 0, 255).astype(np.uint32)
    rec["rgb"] = ((c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]).reshape(h, w)
    row = np.zeros((h, w * 32 + 8), dtype=np.uint8)  # 8 bytes of row padding
    row[:, : w * 32] = np.frombuffer(rec.tobytes(), dtype=np.uint8).reshape(h, w * 32)
    PF = store.types["sensor_msgs/msg/PointField"]
    fields = [PF(name=n, offset=o, datatype=7, count=1) for n, o in (("x", 0), ("y", 4), ("z", 8))]
    fields.append(PF(name="rgb", offset=16, datatype=7 if rgb_type == "float" else 6, count=1))
    return store.types["sensor_msgs/msg/PointCloud2"](
        header=_header(store, ros, ns, frame), height=h, width=w, fields=fields, is_bigendian=False, point_step=32,
        row_step=w * 32 + 8, data=row.ravel(), is_dense=False)


def _joint_msg(store, ros: int, ns: int, names, values):
    return store.types["sensor_msgs/msg/JointState"](
        header=_header(store, ros, ns, ""), name=list(names), position=np.asarray(values, dtype=float),
        velocity=np.zeros(0), effort=np.zeros(0))


def _write(path: Path, ros: int, store, msgs, storage: str = "sqlite3") -> Path:
    """Write (topic, type, ns, message) with rosbags' own ROS 1 or ROS 2 writer."""
    msgs = sorted(msgs, key=lambda m: m[2])
    if ros == 1:
        with Writer1(path) as w:
            conns: dict = {}
            for topic, typ, ns, msg in msgs:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, typ, typestore=store)
                w.write(conns[topic], ns, store.serialize_ros1(msg, typ))
    else:
        plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
        with Writer2(path, version=9, storage_plugin=plugin) as w:
            conns = {}
            for topic, typ, ns, msg in msgs:
                if topic not in conns:
                    conns[topic] = w.add_connection(topic, typ, typestore=store)
                w.write(conns[topic], ns, store.serialize_cdr(msg, typ))
    return path


def _recording(demo: Path, ros: int):
    """Messages of a recording of ``demo``: each object's views in its own window, the skeleton with
    an extra joint and a shuffled name order, each state model (turntable frame) in a window."""
    store = _store(ros)
    meta = json.loads((demo / "meta.json").read_text())
    msgs, windows, t = [], {}, T0
    for oid, entries in meta["views"].items():
        start = t
        for e in entries:
            t += SEC // 2
            cloud = read_cloud(demo / e["file"])
            msgs.append(("/kinect/points", "sensor_msgs/msg/PointCloud2", t, _cloud_msg(store, ros, t, cloud)))
            msgs.append(("/turntable/angle", "std_msgs/msg/Float64", t, store.types["std_msgs/msg/Float64"](data=e["angle_rad"])))
        t += SEC
        windows[oid] = ((start - T0) / SEC, (t - T0) / SEC)
    stream = read_skeleton(demo)
    names = [*stream.names[::-1], "head_pan"]
    t_skel = t + SEC
    for ti, row in zip(stream.t, stream.angles, strict=True):
        ns = t_skel + round(float(ti) * SEC)
        msgs.append(("/skeleton", "sensor_msgs/msg/JointState", ns, _joint_msg(store, ros, ns, names, [*row[::-1], 0.3])))
        t = ns
    states = []
    for i, _s in enumerate(meta["states"], start=1):
        t += SEC
        model = read_cloud(demo / "states" / f"step_{i}.ply")
        msgs.append(("/kinect/points", "sensor_msgs/msg/PointCloud2", t, _cloud_msg(store, ros, t, model, frame="turntable")))
        states.append(((t - T0) / SEC - 0.25, (t - T0) / SEC + 0.25))
    shift = (min(m[2] for m in msgs) - T0) / SEC  # windows count from the bag's first message
    windows = {k: (a - shift, b - shift) for k, (a, b) in windows.items()}
    return store, msgs, windows, [(a - shift, b - shift) for a, b in states], stream


def _assert_same_folder(a: Path, b: Path, *, tol: float = 1e-6) -> None:
    """Views (points, colours, angles), skeleton and state models of ``b`` equal ``a``'s."""
    ma, mb = json.loads((a / "meta.json").read_text()), json.loads((b / "meta.json").read_text())
    assert sorted(ma["views"]) == sorted(mb["views"])
    for oid, ea in ma["views"].items():
        eb = mb["views"][oid]
        assert len(ea) == len(eb), oid
        for x, y in zip(ea, eb, strict=True):
            ca, cb = read_cloud(a / x["file"]), read_cloud(b / y["file"])
            assert ca.shape == cb.shape
            np.testing.assert_allclose(cb[:, :3], ca[:, :3], atol=tol)  # float32 in the bag
            np.testing.assert_allclose(cb[:, 3:], ca[:, 3:], atol=0.5 / 255 + 1e-9)
            assert y["angle_rad"] == pytest.approx(x["angle_rad"], abs=1e-9)
    sa, sb = read_skeleton(a), read_skeleton(b)
    assert sb.names == sa.names
    np.testing.assert_allclose(sb.t - sb.t[0], sa.t - sa.t[0], atol=2e-9)
    np.testing.assert_allclose(sb.angles, sa.angles, atol=1e-12)
    for i in range(1, len(ma["states"]) + 1):
        pa, pb = read_cloud(a / "states" / f"step_{i}.ply"), read_cloud(b / "states" / f"step_{i}.ply")
        np.testing.assert_allclose(pb[:, :3], pa[:, :3], atol=tol)
    assert np.allclose(mb["camera"]["T_cam_turntable"], ma["camera"]["T_cam_turntable"])


# ------------------------------------------------------------------ round trips


@pytest.mark.parametrize(("name", "ros", "storage"), [("rec.bag", 1, ""), ("rec_db3", 2, "sqlite3"), ("rec_mcap", 2, "mcap")])
def test_recorded_bag_with_time_windows_round_trips_the_folder(small_demo, tmp_path, name, ros, storage) -> None:
    store, msgs, windows, states, _ = _recording(small_demo, ros)
    bag = _write(tmp_path / name, ros, store, msgs, storage)
    opts = bags.ImportOptions(
        rig=bags.read_rig(small_demo / "meta.json"),
        objects=tuple((oid, bags.Selection(None, a, b)) for oid, (a, b) in windows.items()),
        states=tuple(bags.Selection(None, a, b) for a, b in states),
        joints=tuple(read_skeleton(small_demo).names), extract=False)
    res = bags.import_bag(bag, tmp_path / "out", opts)
    assert res.objects == {"baseboard": 4, "bolt": 2, "hammer": 4} and res.states == 2
    assert res.topics["scans"] == "/kinect/points" and res.topics["angle"] == "/turntable/angle"
    _assert_same_folder(small_demo, tmp_path / "out")
    got = read_demo_folder(tmp_path / "out")  # what pad learn reads
    assert [o.folder for o in got.objects] == ["baseboard", "bolt", "hammer"] and len(got.states) == 2
    assert json.loads((tmp_path / "out" / "meta.json").read_text())["simulated"] is False


@pytest.mark.parametrize(("name", "storage"), [("demo.bag", "sqlite3"), ("demo_ros2", "mcap")])
def test_exported_bag_imports_with_no_options_but_the_rig(small_demo, tmp_path, name, storage) -> None:
    res = bags.export_bag(small_demo, tmp_path / name, storage=storage)
    assert res.ros == (1 if name.endswith(".bag") else 2)
    s = bags.summarize(res.path)
    assert {t.name: t.msgtype for t in s.topics}["/camera/depth_registered/points"] == "sensor_msgs/msg/PointCloud2"
    out = bags.import_bag(res.path, tmp_path / "out", bags.ImportOptions(rig=bags.read_rig(small_demo / "meta.json"), extract=False))
    assert out.topics["labels"] == "/pad/label"
    _assert_same_folder(small_demo, tmp_path / "out")


def test_raw_kinect_frames_are_cropped_to_the_turntable_as_the_rig_does(tmp_path) -> None:
    """Whole-scene clouds (organised, NaN holes) -> the same views as the rig's extraction."""
    tt = Turntable(camera=RGBDCamera().scaled(320, 240))
    from domains.catalogue import load_catalogue
    from perception.meshes import object_mesh, resting_pose

    spec = load_catalogue().get("baseboard")
    other = load_catalogue().get("bolt")
    frames = {}
    for oid, sp in (("baseboard", spec), ("bolt", other)):
        frames[oid] = tt.scan([Body(object_mesh(sp), resting_pose(sp), sp.id)], 3, seed=1)
    store, msgs, t = _store(1), [], T0
    for fr, angles in frames.values():
        for f, a in zip(fr, angles, strict=True):
            t += SEC
            msgs.append(("/camera/depth_registered/points", "sensor_msgs/msg/PointCloud2", t,
                         _cloud_msg(store, 1, t, f.cloud(), rgb_type="uint", organised_shape=f.depth.shape)))
            msgs.append(("/turntable/angle", "std_msgs/msg/Float64", t, store.types["std_msgs/msg/Float64"](data=float(a))))
    t += SEC
    msgs.append(("/camera/depth_registered/points", "sensor_msgs/msg/PointCloud2", t,
                 _cloud_msg(store, 1, t, frames["baseboard"][0][0].cloud(), organised_shape=frames["baseboard"][0][0].depth.shape)))
    for k in range(3):
        msgs.append(("/joints", "sensor_msgs/msg/JointState", t + k, _joint_msg(store, 1, t + k, ["a", "b"], [k, -k])))
    bag = _write(tmp_path / "raw.bag", 1, store, msgs)
    rig = {"camera": {"T_cam_turntable": tt.T_cam_top(0.0).tolist()}, "turntable": {"radius_m": tt.radius_m}}
    res = bags.import_bag(bag, tmp_path / "out", bags.ImportOptions(
        rig=rig, objects=(("baseboard", bags.parse_selection(":2.5")), ("bolt", bags.parse_selection("2.5:5.5"))),
        states=(bags.parse_selection("5.5:"),)))
    assert res.objects == {"baseboard": 3, "bolt": 3} and res.channels == ("a", "b")
    meta = json.loads((tmp_path / "out" / "meta.json").read_text())
    for oid, (fr, angles) in frames.items():
        expect = object_views(tt, fr, angles)
        for e, v, a in zip(meta["views"][oid], expect, angles, strict=True):
            got = read_cloud(tmp_path / "out" / e["file"])
            assert e["angle_rad"] == pytest.approx(a, abs=1e-9)
            assert len(got) == len(v) > 50
            d, _ = cKDTree(v[:, :3]).query(got[:, :3])
            assert d.max() < 1e-6  # float32 points of the same extraction
            np.testing.assert_allclose(np.sort(got[:, 3]), np.sort(v[:, 3]), atol=0.5 / 255 + 1e-9)
    # the state: 1 raw view (no angle topic value after 6 s: the last angle is held) fused in the turntable frame
    assert read_cloud(tmp_path / "out" / "states" / "step_1.ply").shape[1] == 6


@pytest.mark.parametrize("encoding", ["16UC1", "32FC1"])
def test_depth_images_with_camera_info_and_bgr_colour_become_views_and_depth_folders(tmp_path, encoding) -> None:
    tt = Turntable(camera=RGBDCamera().scaled(320, 240))
    from domains.catalogue import load_catalogue
    from perception.meshes import object_mesh, resting_pose

    store, msgs, t = _store(2), [], T0
    truth = {}
    for oid in ("nut", "bolt"):
        sp = load_catalogue().get(oid)
        fr, angles = tt.scan([Body(object_mesh(sp), resting_pose(sp), sp.id)], 2, seed=2)
        truth[oid] = (fr, angles)
        msgs.append(("/pad/label", "std_msgs/msg/String", t, store.types["std_msgs/msg/String"](data=f"object {oid}")))
        for f in fr:
            t += SEC
            d = f.depth
            if encoding == "16UC1":
                raw = np.where(np.isfinite(d), np.round(d * 1000), 0).astype("<u2")
            else:
                raw = d.astype("<f4")
            Img = store.types["sensor_msgs/msg/Image"]
            h, w = d.shape
            msgs.append(("/camera/depth/image_raw", "sensor_msgs/msg/Image", t, Img(
                header=_header(store, 2, t, "camera"), height=h, width=w, encoding=encoding, is_bigendian=0,
                step=w * raw.itemsize, data=np.frombuffer(raw.tobytes(), dtype=np.uint8))))
            bgr = np.ascontiguousarray(f.color[..., ::-1])
            tc = t + 20_000_000  # colour 20 ms after depth, as unsynchronised drivers publish
            msgs.append(("/camera/rgb/image_color", "sensor_msgs/msg/Image", tc, Img(
                header=_header(store, 2, tc, "camera"), height=h, width=w, encoding="bgr8", is_bigendian=0,
                step=w * 3, data=bgr.ravel())))
        t += SEC
    msgs.append(("/pad/label", "std_msgs/msg/String", t, store.types["std_msgs/msg/String"](data="state")))
    t += SEC
    again = dataclasses.replace(msgs[1][3], header=_header(store, 2, t, "camera"))  # the nut, viewed as a state
    msgs.append(("/camera/depth/image_raw", "sensor_msgs/msg/Image", t, again))
    msgs.append(("/pad/label", "std_msgs/msg/String", t + SEC, store.types["std_msgs/msg/String"](data="none")))
    intr = tt.camera.intrinsics
    K = np.array([intr.fx, 0, intr.cx, 0, intr.fy, intr.cy, 0, 0, 1], dtype=float)
    info = store.types["sensor_msgs/msg/CameraInfo"](
        header=_header(store, 2, T0, "camera"), height=intr.height, width=intr.width, distortion_model="plumb_bob",
        d=np.zeros(5), k=K, r=np.eye(3).ravel(), p=np.zeros(12), binning_x=0, binning_y=0,
        roi=store.types["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False))
    msgs.append(("/camera/depth/camera_info", "sensor_msgs/msg/CameraInfo", T0, info))
    for k in range(4):
        msgs.append(("/skeleton", "sensor_msgs/msg/JointState", T0 + k * SEC // 20,
                     _joint_msg(store, 2, T0 + k * SEC // 20, ["j"], [0.1 * k])))
    bag = _write(tmp_path / "depth", 2, store, msgs)
    rig = {"camera": {"T_cam_turntable": tt.T_cam_top(0.0).tolist()}, "turntable": {"radius_m": tt.radius_m}}
    res = bags.import_bag(bag, tmp_path / "out", bags.ImportOptions(rig=rig))
    assert res.topics["color"] == "/camera/rgb/image_color" and res.topics["camera_info"] == "/camera/depth/camera_info"
    assert res.objects == {"nut": 2, "bolt": 2} and res.samples == 4
    meta = json.loads((tmp_path / "out" / "meta.json").read_text())
    assert meta["camera"]["intrinsics"]["fx"] == pytest.approx(intr.fx)
    frames = sorted((tmp_path / "out" / "frames" / "object_nut").iterdir())
    assert len(frames) == 2 and {p.name for p in frames[0].iterdir()} == {"depth.png", "color.png", "intrinsics.json"}
    fr, angles = truth["nut"]
    organised = read_cloud(frames[0])  # the §6 depth folder reads back as the frame's cloud
    assert organised.shape == (240, 320, 6)
    ok = np.isfinite(fr[0].depth)
    assert np.array_equal(np.isfinite(organised[..., 2]), ok)
    np.testing.assert_allclose(organised[..., 2][ok], fr[0].depth[ok], atol=0.0005)
    np.testing.assert_allclose(organised[..., 3:][ok], fr[0].color[ok] / 255.0, atol=1e-9)  # bgr8 -> rgb
    view = read_cloud(tmp_path / "out" / meta["views"]["nut"][0]["file"])
    expect = object_views(tt, fr[:1], angles[:1])[0]
    d, _ = cKDTree(expect[:, :3]).query(view[:, :3])
    assert abs(len(view) - len(expect)) <= 0.05 * len(expect) and np.median(d) < 0.0005
    # no angle topic: the two views of an object are taken half a turn apart
    assert [e["angle_rad"] for e in meta["views"]["nut"]] == pytest.approx([0.0, math.pi])


# ------------------------------------------------------------------ messages


def test_organised_pointcloud2_keeps_nans_and_unpacks_float_rgb() -> None:
    store = _store(2)
    cloud = np.zeros((2, 3, 6))
    cloud[..., 0] = np.arange(6).reshape(2, 3) * 0.01
    cloud[..., 2] = 0.7
    cloud[0, 1, :3] = np.nan
    cloud[..., 3:] = [1.0, 128 / 255, 0.0]
    out = bags.pointcloud2_to_array(_cloud_msg(store, 2, T0, cloud, organised_shape=(2, 3)))
    assert out.shape == (2, 3, 6)
    assert np.isnan(out[0, 1, :3]).all() and np.isfinite(out[1]).all()
    np.testing.assert_allclose(out[1, 2, :3], [0.05, 0.0, 0.7], atol=1e-7)
    np.testing.assert_allclose(out[1, 0, 3:], [1.0, 128 / 255, 0.0])


def test_pointcloud2_reads_big_endian_and_separate_colour_channels() -> None:
    store = _store(1)
    rec = np.zeros(2, dtype=[("x", ">f8"), ("y", ">f8"), ("z", ">f8"), ("r", "u1"), ("g", "u1"), ("b", "u1")])
    rec["x"], rec["z"], rec["r"], rec["b"] = [0.1, 0.2], [1.0, 2.0], [255, 0], [0, 51]
    PF = store.types["sensor_msgs/msg/PointField"]
    fields = [PF(name=n, offset=o, datatype=d, count=1) for n, o, d in
              (("x", 0, 8), ("y", 8, 8), ("z", 16, 8), ("r", 24, 2), ("g", 25, 2), ("b", 26, 2))]
    msg = store.types["sensor_msgs/msg/PointCloud2"](
        header=_header(store, 1, T0, "c"), height=1, width=2, fields=fields, is_bigendian=True, point_step=27,
        row_step=54, data=np.frombuffer(rec.tobytes(), dtype=np.uint8), is_dense=True)
    out = bags.pointcloud2_to_array(msg)
    np.testing.assert_allclose(out, [[0.1, 0, 1.0, 1.0, 0, 0], [0.2, 0, 2.0, 0, 0, 0.2]])


def test_unsupported_image_encodings_and_bad_clouds_are_input_errors() -> None:
    store = _store(2)
    Img = store.types["sensor_msgs/msg/Image"]
    img = Img(header=_header(store, 2, T0, "c"), height=1, width=1, encoding="yuv422", is_bigendian=0, step=2,
              data=np.zeros(2, dtype=np.uint8))
    with pytest.raises(BagError, match="depth image encoding 'yuv422' is not supported; known: 16UC1"):
        bags.depth_image_to_metres(img)
    with pytest.raises(BagError, match="colour image encoding 'yuv422'"):
        bags.color_image_to_rgb(img)
    short = Img(header=_header(store, 2, T0, "c"), height=2, width=2, encoding="16UC1", is_bigendian=0, step=4,
                data=np.zeros(6, dtype=np.uint8))
    with pytest.raises(BagError, match="data holds 6 bytes"):
        bags.depth_image_to_metres(short)
    msg = _cloud_msg(store, 2, T0, np.zeros((1, 6)))
    msg.fields = [f for f in msg.fields if f.name != "z"]
    with pytest.raises(BagError, match="lacks field"):
        bags.pointcloud2_to_array(msg)


def test_selections_parse_windows_and_topics() -> None:
    assert bags.parse_selection("12.5:40") == bags.Selection(None, 12.5, 40.0)
    assert bags.parse_selection(":3") == bags.Selection(None, -math.inf, 3.0)
    assert bags.parse_selection("/scans/bolt") == bags.Selection("/scans/bolt")
    assert bags.parse_selection("/s@1:2") == bags.Selection("/s", 1.0, 2.0)
    assert bags.parse_object("bolt=1:") == ("bolt", bags.Selection(None, 1.0, math.inf))
    for bad in ("3:1", "abc", "1:x"):
        with pytest.raises(BagError):
            bags.parse_selection(bad)
    with pytest.raises(BagError, match="expected ID="):
        bags.parse_object("bolt")


# ------------------------------------------------------------------ refusals


def test_bad_bags_topics_and_windows_are_one_clear_error(small_demo, tmp_path) -> None:
    rig = bags.read_rig(small_demo / "meta.json")
    (tmp_path / "junk.bag").write_bytes(b"not a bag at all")
    with pytest.raises(BagError, match="not a readable ROS bag"):
        bags.summarize(tmp_path / "junk.bag")
    with pytest.raises(BagError, match="no such bag"):
        bags.summarize(tmp_path / "missing.bag")
    with pytest.raises(BagError, match="not a readable ROS bag"):
        bags.summarize(small_demo)  # a folder without metadata.yaml
    bag = bags.export_bag(small_demo, tmp_path / "d.bag").path
    with pytest.raises(BagError, match="no topic '/nope'; topics: /camera"):
        bags.import_bag(bag, tmp_path / "o1", bags.ImportOptions(rig=rig, skeleton_topic="/nope"))
    with pytest.raises(BagError, match="is std_msgs/msg/Float64; the skeleton stream must be"):
        bags.import_bag(bag, tmp_path / "o2", bags.ImportOptions(rig=rig, skeleton_topic="/turntable/angle"))
    overlap = (("baseboard", bags.parse_selection("0:7")), ("bolt", bags.parse_selection("5:9")))
    with pytest.raises(BagError, match="falls in two selections"):
        bags.import_bag(bag, tmp_path / "o3", bags.ImportOptions(rig=rig, objects=overlap, states=(bags.parse_selection("20:"),)))
    with pytest.raises(BagError, match="no scan for object bolt"):
        bags.import_bag(bag, tmp_path / "o4", bags.ImportOptions(
            rig=rig, objects=(("baseboard", bags.parse_selection("0:5")), ("bolt", bags.parse_selection("1000:1001"))),
            states=(bags.parse_selection("20:"),), extract=False))
    with pytest.raises(BagError, match="camera.T_cam_turntable"):
        bags.import_bag(bag, tmp_path / "o5", bags.ImportOptions(rig={}))
    assert not any((tmp_path / n).exists() for n in ("o1", "o2", "o3", "o4", "o5"))
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no half-built folder left
    assert issubclass(BagError, InputError) and BagError("x").exit_code == 2


def test_foreign_folders_are_refused_and_a_previous_import_replaced(small_demo, tmp_path) -> None:
    rig = bags.read_rig(small_demo / "meta.json")
    bag = bags.export_bag(small_demo, tmp_path / "d2").path
    user = tmp_path / "mine"
    user.mkdir()
    (user / "notes.txt").write_text("keep me")
    with pytest.raises(BagError, match="not written by pad import-bag"):
        bags.import_bag(bag, user, bags.ImportOptions(rig=rig, extract=False))
    assert (user / "notes.txt").read_text() == "keep me" and len(list(user.iterdir())) == 1
    with pytest.raises(BagError, match="not written by pad import-bag"):
        bags.import_bag(bag, small_demo, bags.ImportOptions(rig=rig, extract=False))  # a pad demonstrate folder
    out = tmp_path / "imp"
    bags.import_bag(bag, out, bags.ImportOptions(rig=rig, extract=False))
    (out / "stale.txt").write_text("from the last import")
    bags.import_bag(bag, out, bags.ImportOptions(rig=rig, extract=False, max_views=1))
    assert not (out / "stale.txt").exists()
    meta = json.loads((out / "meta.json").read_text())
    assert {k: len(v) for k, v in meta["views"].items()} == {"baseboard": 1, "bolt": 1, "hammer": 1}
    assert meta["imported"]["format"] == bags.IMPORT_FORMAT
    with pytest.raises(BagError, match="exists; a bag is never overwritten"):
        bags.export_bag(small_demo, bag)


def test_skeleton_times_from_stamps_or_receive_time_and_joints_by_name(tmp_path) -> None:
    store, msgs = _store(1), []
    pts = np.random.default_rng(0).uniform(-0.02, 0.02, (50, 6)) + [0, 0, 0.7, 0.5, 0.5, 0.5]
    for k, oid in enumerate(("a", "b")):
        msgs.append(("/pad/label", "std_msgs/msg/String", T0 + k * SEC, store.types["std_msgs/msg/String"](data=f"object {oid}")))
        msgs.append(("/points", "sensor_msgs/msg/PointCloud2", T0 + k * SEC + 1, _cloud_msg(store, 1, T0 + k * SEC + 1, pts)))
    msgs.append(("/pad/label", "std_msgs/msg/String", T0 + 2 * SEC, store.types["std_msgs/msg/String"](data="state 1")))
    msgs.append(("/points", "sensor_msgs/msg/PointCloud2", T0 + 2 * SEC + 1, _cloud_msg(store, 1, T0 + 2 * SEC + 1, pts, frame="turntable")))
    # (receive time, header stamp (0 = unset), names, values): the order changes, one lacks "y", two share a stamp
    rows = [(3.0, 10.0, ["x", "y"], [1, 2]), (3.1, 10.05, ["y", "x"], [4, 3]), (3.2, 10.10, ["x"], [9]),
            (3.3, 10.05, ["x", "y"], [5, 6]), (3.4, None, ["x", "y"], [7, 8])]
    for recv, stamp, names, vals in rows:
        m = _joint_msg(store, 1, 0 if stamp is None else T0 + round(stamp * SEC), names, vals)
        msgs.append(("/arm", "sensor_msgs/msg/JointState", T0 + round(recv * SEC), m))
    bag = _write(tmp_path / "s.bag", 1, store, msgs)
    rig = {"camera": {"T_cam_turntable": np.eye(4).tolist()}}
    res = bags.import_bag(bag, tmp_path / "o1", bags.ImportOptions(rig=rig, extract=False, joints=("x", "y"), clock="bag"))
    s = read_skeleton(tmp_path / "o1")
    np.testing.assert_allclose(s.t, [3.0, 3.1, 3.3, 3.4], atol=1e-9)
    np.testing.assert_allclose(s.angles, [[1, 2], [3, 4], [5, 6], [7, 8]])
    assert any("without every joint" in n for n in res.notes)
    assert res.objects == {"a": 1, "b": 1} and res.states == 1
    # header stamps, the receive time where the stamp is unset; of two equal stamps the later sample
    res = bags.import_bag(bag, tmp_path / "o2", bags.ImportOptions(rig=rig, extract=False, joints=("x", "y")))
    s = read_skeleton(tmp_path / "o2")
    np.testing.assert_allclose(s.t, [3.4, 10.0, 10.05], atol=1e-9)
    np.testing.assert_allclose(s.angles, [[7, 8], [1, 2], [5, 6]])
    assert any("repeated time stamp" in n for n in res.notes)


def test_calibration_from_tf_static_is_chained_and_used_instead_of_a_rig_file(small_demo, tmp_path) -> None:
    from scipy.spatial.transform import Rotation

    store = _store(2)
    g = store.types

    def stamped(parent, child, T):
        x, y, z, w = Rotation.from_matrix(T[:3, :3]).as_quat()
        tf = g["geometry_msgs/msg/Transform"](
            translation=g["geometry_msgs/msg/Vector3"](x=T[0, 3], y=T[1, 3], z=T[2, 3]),
            rotation=g["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w))
        return g["geometry_msgs/msg/TransformStamped"](header=_header(store, 2, T0, parent), child_frame_id=child, transform=tf)

    T_link_opt = np.eye(4)
    T_link_opt[:3, :3] = Rotation.from_euler("xyz", [-90, 0, -90], degrees=True).as_matrix()
    T_link_opt[:3, 3] = [0.0, -0.045, 0.0]
    T_world_link = np.eye(4)
    T_world_link[:3, :3] = Rotation.from_euler("y", 45, degrees=True).as_matrix()
    T_world_link[:3, 3] = [-0.5, 0.0, 0.6]
    T_world_tt = np.eye(4)
    T_world_tt[:3, 3] = [0.0, 0.0, 0.04]
    # camera_link is a child of world, the optical frame a child of camera_link, turntable of world
    msgs = [("/tf_static", "tf2_msgs/msg/TFMessage", T0, g["tf2_msgs/msg/TFMessage"](transforms=[
        stamped("world", "camera_link", T_world_link), stamped("camera_link", "camera_optical", T_link_opt),
        stamped("/world", "turntable", T_world_tt)]))]
    bag = _write(tmp_path / "tf", 2, store, msgs)
    expect = np.linalg.inv(T_world_link @ T_link_opt) @ T_world_tt
    np.testing.assert_allclose(bags.static_transform(bag, "camera_optical", "turntable"), expect, atol=1e-12)
    with pytest.raises(BagError, match="does not connect 'camera_optical' to 'plate'"):
        bags.static_transform(bag, "camera_optical", "plate")
    # export-bag publishes the folder's calibration on /tf_static: --tf then replaces --rig
    exported = bags.export_bag(small_demo, tmp_path / "d.bag").path
    res = bags.import_bag(exported, tmp_path / "out", bags.ImportOptions(
        rig={}, tf_frames=(bags.EXPORT_CAMERA_FRAME, "turntable"), extract=False))
    meta = json.loads((tmp_path / "out" / "meta.json").read_text())
    T_rig = json.loads((small_demo / "meta.json").read_text())["camera"]["T_cam_turntable"]
    np.testing.assert_allclose(meta["camera"]["T_cam_turntable"], T_rig, atol=1e-12)
    assert res.states == 2 and meta["camera"]["tf_frames"] == [bags.EXPORT_CAMERA_FRAME, "turntable"]


def test_a_split_ros1_recording_is_read_as_one(small_demo, tmp_path) -> None:
    store, msgs, windows, states, _ = _recording(small_demo, 1)
    msgs.sort(key=lambda m: m[2])
    cut = msgs[len(msgs) // 2][2]  # as `rosbag record --split` cuts: by time, every topic
    first = _write(tmp_path / "rec_0.bag", 1, store, [m for m in msgs if m[2] < cut])
    second = _write(tmp_path / "rec_1.bag", 1, store, [m for m in msgs if m[2] >= cut])
    opts = bags.ImportOptions(
        rig=bags.read_rig(small_demo / "meta.json"), extract=False, joints=tuple(read_skeleton(small_demo).names),
        objects=tuple((oid, bags.Selection(None, a, b)) for oid, (a, b) in windows.items()),
        states=tuple(bags.Selection(None, a, b) for a, b in states))
    assert bags.summarize([first, second]).topic("/skeleton").count == len(read_skeleton(small_demo))
    bags.import_bag([first, second], tmp_path / "out", opts)
    _assert_same_folder(small_demo, tmp_path / "out")
    with pytest.raises(BagError, match="only as ROS 1 .bag files"):
        bags.summarize([first, small_demo])
