"""Cloud forms, PCD/PLY/depth-folder readers and writers, refusal of bad input."""

from __future__ import annotations

import json

import numpy as np
import open3d as o3d
import pytest

from domains.errors import CloudError
from perception.io import (
    Intrinsics,
    as_points,
    read_cloud,
    to_o3d,
    write_cloud,
    write_depth_folder,
)


def _cloud(n: int = 50, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.hstack([rng.uniform(-1, 1, (n, 3)), rng.uniform(0, 1, (n, 3))])


def test_as_points_accepts_every_contract_form() -> None:
    c = _cloud()
    xyz, rgb = as_points(c)
    assert xyz.shape == (50, 3) and rgb is not None and np.allclose(rgb, c[:, 3:])
    xyz3, rgb3 = as_points(c[:, :3])
    assert rgb3 is None and np.allclose(xyz3, c[:, :3])
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(c[:, :3]))
    pcd.colors = o3d.utility.Vector3dVector(c[:, 3:])
    xyzp, rgbp = as_points(pcd)
    assert np.allclose(xyzp, c[:, :3]) and rgbp is not None and np.allclose(rgbp, c[:, 3:])
    org = c[:48].reshape(6, 8, 6).copy()
    org[0, 0, :3] = np.nan
    org[1, 2, 2] = np.inf
    xyzo, _ = as_points(org)
    assert xyzo.shape == (46, 3) and np.isfinite(xyzo).all()


def test_to_o3d_drops_nan_points_and_keeps_colours() -> None:
    c = _cloud()
    c[3, 0] = np.nan
    pcd = to_o3d(c)
    assert len(pcd.points) == 49 and pcd.has_colors()


@pytest.mark.parametrize(
    "bad, words",
    [
        (np.zeros((0, 3)), "empty"),
        (np.full((10, 3), np.nan), "no finite points"),
        (np.full((4, 5, 6), np.nan), "no finite points"),
        (np.zeros((10, 4)), "must be"),
        (np.array(["a", "b", "c"]), "not a point cloud"),
        ("hello", "not a point cloud"),
    ],
)
def test_rejects_bad_clouds_with_clear_message(bad: object, words: str) -> None:
    with pytest.raises(CloudError, match=words):
        as_points(bad)  # type: ignore[arg-type]


def test_accepts_single_point() -> None:
    xyz, _ = as_points(np.array([[0.1, 0.2, 0.3]]))
    assert xyz.shape == (1, 3)


def test_refuses_more_than_five_million_points_without_copying() -> None:
    big = np.broadcast_to(np.zeros(3), (5_000_001, 3))  # a view: no memory for the test
    with pytest.raises(CloudError, match="5,000,000"):
        as_points(big)


@pytest.mark.parametrize("ext", [".ply", ".pcd"])
def test_write_then_read_roundtrips_points_and_colours(tmp_path, ext: str) -> None:
    c = _cloud(200)
    path = write_cloud(tmp_path / f"c{ext}", c)
    back = read_cloud(path)
    assert back.shape == (200, 6)
    assert np.allclose(back[:, :3], c[:, :3], atol=1e-6)
    assert np.allclose(back[:, 3:], c[:, 3:], atol=1 / 255)


def test_pcd_keeps_organized_shape_and_nans(tmp_path) -> None:
    org = _cloud(12).reshape(3, 4, 6).copy()
    org[1, 1, :3] = np.nan
    back = read_cloud(write_cloud(tmp_path / "o.pcd", org))
    assert back.shape == (3, 4, 6)
    assert np.isnan(back[1, 1, :3]).all() and np.isfinite(back[0, 0]).all()


def test_reads_ascii_pcd_with_packed_rgb(tmp_path) -> None:
    packed = np.array([(255 << 16) | (128 << 8) | 0], dtype=np.uint32).view(np.float32)[0]
    text = (
        "VERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\n"
        f"WIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n1 2 3 {float(packed)!r}\nnan nan nan {float(packed)!r}\n"
    )
    (tmp_path / "a.pcd").write_text(text)
    back = read_cloud(tmp_path / "a.pcd")
    assert back.shape == (1, 6)
    assert np.allclose(back[0], [1, 2, 3, 1.0, 128 / 255, 0.0])


@pytest.mark.parametrize("name", ["junk.pcd", "junk.ply"])
def test_rejects_binary_junk(tmp_path, name: str) -> None:
    (tmp_path / name).write_bytes(np.random.default_rng(0).bytes(4000))
    with pytest.raises(CloudError):
        read_cloud(tmp_path / name)


def test_rejects_truncated_ply_and_unknown_extension(tmp_path) -> None:
    (tmp_path / "t.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 100\nproperty float x\nproperty float y\nproperty float z\nend_header\n\x00\x01")
    with pytest.raises(CloudError):
        read_cloud(tmp_path / "t.ply")
    (tmp_path / "c.xyz").write_text("1 2 3\n")
    with pytest.raises(CloudError, match="known: .pcd, .ply"):
        read_cloud(tmp_path / "c.xyz")
    with pytest.raises(CloudError, match="no such file"):
        read_cloud(tmp_path / "missing.pcd")


def test_rejects_pcd_header_claiming_too_many_points(tmp_path) -> None:
    (tmp_path / "big.pcd").write_text("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 6000000\nHEIGHT 1\nPOINTS 6000000\nDATA binary\n")
    with pytest.raises(CloudError, match="at most"):
        read_cloud(tmp_path / "big.pcd")


def test_depth_folder_roundtrip_back_projects_with_intrinsics(tmp_path) -> None:
    intr = Intrinsics(fx=50.0, fy=50.0, cx=15.5, cy=11.5, width=32, height=24, depth_scale=1000.0)
    depth = np.full((24, 32), 0.8)
    depth[0, 0] = 0.0  # missing
    color = np.zeros((24, 32, 3), dtype=np.uint8)
    color[..., 0] = 200
    write_depth_folder(tmp_path / "frame", depth, intr, color)
    cloud = read_cloud(tmp_path / "frame")
    assert cloud.shape == (24, 32, 6)
    assert np.isnan(cloud[0, 0, 2])
    assert np.allclose(cloud[5, 7, 2], 0.8)
    assert np.isclose(cloud[5, 7, 0], (7 - 15.5) / 50 * 0.8)
    assert np.isclose(cloud[5, 7, 3], 200 / 255)


def test_depth_folder_with_bad_intrinsics_is_refused(tmp_path) -> None:
    intr = Intrinsics(fx=50.0, fy=50.0, cx=15.5, cy=11.5, width=32, height=24)
    write_depth_folder(tmp_path / "f", np.full((24, 32), 0.5), intr)
    (tmp_path / "f" / "intrinsics.json").write_text(json.dumps({"fx": 1}))
    with pytest.raises(CloudError, match="lack"):
        read_cloud(tmp_path / "f")


def test_reads_real_pcl_stereo_cloud_organized_with_colours(reference_dir) -> None:
    cloud = read_cloud(reference_dir / "pointclouds" / "table_scene_mug_stereo_textured.pcd")
    assert cloud.shape == (480, 640, 6)
    xyz, rgb = as_points(cloud)
    assert 100_000 < xyz.shape[0] < 307_200
    assert rgb is not None and rgb.std() > 0.02  # real texture, not a constant colour
    # same points as open3d's own reader
    ref = o3d.io.read_point_cloud(str(reference_dir / "pointclouds" / "table_scene_mug_stereo_textured.pcd"))
    pts = np.asarray(ref.points)
    pts = pts[np.isfinite(pts).all(axis=1)]
    assert pts.shape == xyz.shape and np.allclose(pts, xyz, atol=1e-6)


def _lzf_literals(data: bytes) -> bytes:
    """A valid LZF stream made of literal runs only (<= 32 bytes each)."""
    out = bytearray()
    for i in range(0, len(data), 32):
        chunk = data[i:i + 32]
        out.append(len(chunk) - 1)
        out += chunk
    return bytes(out)


def test_lzf_decoder_handles_literals_and_overlapping_back_references() -> None:
    from perception.io import _lzf_decompress

    # "ab" then a back reference of length 6 at distance 2: overlapping copy -> "abababab"
    stream = bytes([1]) + b"ab" + bytes([(6 - 2) << 5 | 0, 1])
    assert _lzf_decompress(stream, 8) == b"abababab"
    # long back reference (length 7 + 2 + extra byte)
    stream = bytes([2]) + b"xyz" + bytes([7 << 5 | 0, 20 - 9, 2])
    assert _lzf_decompress(stream, 23) == b"xyz" * 7 + b"xy"
    with pytest.raises(CloudError, match="LZF"):
        _lzf_decompress(bytes([5]) + b"ab", 6)  # truncated literal run
    with pytest.raises(CloudError, match="LZF"):
        _lzf_decompress(bytes([(3 << 5) | 0, 40]), 5)  # reference before the start


def test_reads_binary_compressed_pcd_column_major(tmp_path) -> None:
    import struct

    xyz = np.array([[0.1, 0.2, 0.3], [0.4, 0.5, 0.6], [np.nan, np.nan, np.nan], [0.7, 0.8, 0.9]], dtype="<f4")
    rgb = np.array([0xFF0000, 0x00FF00, 0, 0x0000FF], dtype="<u4")
    body = b"".join(xyz[:, k].tobytes() for k in range(3)) + rgb.tobytes()  # field by field
    comp = _lzf_literals(body)
    header = (
        b"VERSION 0.7\nFIELDS x y z rgb\nSIZE 4 4 4 4\nTYPE F F F U\nCOUNT 1 1 1 1\n"
        b"WIDTH 2\nHEIGHT 2\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 4\nDATA binary_compressed\n"
    )
    (tmp_path / "c.pcd").write_bytes(header + struct.pack("<II", len(comp), len(body)) + comp)
    cloud = read_cloud(tmp_path / "c.pcd")
    assert cloud.shape == (2, 2, 6)
    assert np.allclose(cloud[0, 1, :3], [0.4, 0.5, 0.6]) and np.isnan(cloud[1, 0, 0])
    assert np.allclose(cloud[0, 0, 3:], [1, 0, 0]) and np.allclose(cloud[1, 1, 3:], [0, 0, 1])
    # the same file cut short is refused, not a crash
    (tmp_path / "cut.pcd").write_bytes((tmp_path / "c.pcd").read_bytes()[:-10])
    with pytest.raises(CloudError):
        read_cloud(tmp_path / "cut.pcd")


def test_depth_folder_rejects_an_8_bit_depth_png(tmp_path) -> None:
    from PIL import Image

    intr = Intrinsics(fx=50.0, fy=50.0, cx=15.5, cy=11.5, width=32, height=24)
    write_depth_folder(tmp_path / "f", np.full((24, 32), 0.5), intr)
    Image.fromarray(np.full((24, 32), 100, dtype=np.uint8)).save(tmp_path / "f" / "depth.png")
    with pytest.raises(CloudError, match="16-bit"):
        read_cloud(tmp_path / "f")
    (tmp_path / "f" / "depth.png").write_bytes(b"not a png at all")
    with pytest.raises(CloudError, match="PNG"):
        read_cloud(tmp_path / "f")


def test_reads_ascii_ply_and_ply_whose_vertices_are_not_first(tmp_path) -> None:
    text = (
        "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\n"
        "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n"
        "0 0 1 255 0 0\n0 1 1 0 0 255\n"
    )
    (tmp_path / "a.ply").write_text(text)
    back = read_cloud(tmp_path / "a.ply")
    assert back.shape == (2, 6) and np.allclose(back[1], [0, 1, 1, 0, 0, 1])
    mesh = o3d.geometry.TriangleMesh.create_box()
    o3d.io.write_triangle_mesh(str(tmp_path / "m.ply"), mesh, write_ascii=True)
    assert read_cloud(tmp_path / "m.ply").shape == (8, 3)


def test_an_unreadable_cloud_file_is_named_in_the_error(tmp_path) -> None:
    from domains.errors import CloudError
    from perception.io import read_cloud

    f = tmp_path / "nan.ply"
    f.write_text("ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
                 "property float z\nend_header\nnan nan nan\nnan nan nan\n")
    with pytest.raises(CloudError, match=r"nan\.ply: cloud has no finite points"):
        read_cloud(f)


def test_glitch_coordinates_are_dropped_like_nan() -> None:
    # A flipped exponent bit in a binary file gives a point 1e30 m away: not a measurement.
    c = _cloud()[:, :3]
    c[4] = [1e30, 0.0, 0.0]
    c[7] = [0.0, -3e8, 0.0]
    xyz, _ = as_points(c)
    assert xyz.shape == (48, 3) and np.abs(xyz).max() <= 1.0
    with pytest.raises(CloudError, match="beyond"):
        as_points(np.full((5, 3), 1e30))


def test_a_binary_pcd_with_a_corrupt_coordinate_still_reads(tmp_path) -> None:
    write_cloud(tmp_path / "c.pcd", _cloud())
    raw = bytearray((tmp_path / "c.pcd").read_bytes())
    body = raw.index(b"DATA binary\n") + len(b"DATA binary\n")
    raw[body + 3] = 0x7E  # the first point's x: float32 exponent bits -> ~1e38
    (tmp_path / "c.pcd").write_bytes(bytes(raw))
    xyz, _ = as_points(read_cloud(tmp_path / "c.pcd"))
    assert len(xyz) == 49


def test_voxel_grid_overflow_is_a_cloud_error() -> None:
    from perception.clouds import voxel_down

    pcd = to_o3d(_cloud())
    assert len(voxel_down(pcd, 0.1).points) > 0
    with pytest.raises(CloudError, match="too many"):
        voxel_down(pcd, 1e-12)


def test_non_finite_intrinsics_are_refused(tmp_path) -> None:
    intr = Intrinsics(fx=50.0, fy=50.0, cx=15.5, cy=11.5, width=32, height=24)
    write_depth_folder(tmp_path / "f", np.full((24, 32), 0.5), intr)
    (tmp_path / "f" / "intrinsics.json").write_text(
        json.dumps({"fx": "nan", "fy": 50, "cx": 15.5, "cy": 11.5, "width": 32, "height": 24})
    )
    with pytest.raises(CloudError, match="finite"):
        read_cloud(tmp_path / "f")
