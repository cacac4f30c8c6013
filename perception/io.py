"""Reading and writing point clouds: PCD (ascii/binary/binary_compressed), PLY, depth images.

``read_cloud`` returns an array cloud: organized (H,W,3|6) with NaN where
depth is missing when the file is organized, else (N,3|6) finite points. ``write_cloud``
writes PCD (organized kept) or binary PLY atomically.
"""

from __future__ import annotations

import io as _io
import json
import os
import struct
from pathlib import Path

import numpy as np

from domains.errors import CloudError
from domains.files import write_atomic
from perception.clouds import (
    MAX_POINTS,
    Cloud,
    Intrinsics,
    as_points,
    depth_to_cloud,
    is_organized,
    to_o3d,
)

__all__ = [
    "MAX_POINTS", "Cloud", "Intrinsics", "as_points", "to_o3d", "read_cloud", "write_cloud",
    "read_pcd", "read_pcd_fields", "write_pcd", "read_ply", "write_ply", "read_depth_folder", "write_depth_folder",
    "depth_to_cloud", "FORMATS",
]

#: Extensions ``read_cloud`` understands (a folder is read as a depth-image frame).
FORMATS = (".pcd", ".ply")
DEPTH_NAMES = ("depth.png",)
COLOR_NAMES = ("color.png", "colour.png", "rgb.png")


def read_cloud(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a PCD or PLY file, or a depth-image folder, into an array cloud."""
    p = Path(path)
    if p.is_dir():
        return read_depth_folder(p)
    if not p.is_file():
        raise CloudError(f"{p}: no such file or folder")
    ext = p.suffix.lower()
    readers = {".pcd": read_pcd, ".ply": read_ply}
    if ext not in readers:
        raise CloudError(f"{p}: unknown cloud format '{ext or p.name}'; known: .pcd, .ply, depth-image folder")
    try:
        return readers[ext](p)
    except CloudError as err:  # an empty or all-NaN file: say which file, not only "cloud"
        if str(err).startswith(str(p)):
            raise
        raise CloudError(f"{p}: {err}") from err


def write_cloud(path: str | os.PathLike[str], cloud: Cloud) -> Path:
    """Write ``cloud`` to ``path`` (.pcd keeps organized clouds, .ply finite points) atomically."""
    p = Path(path)
    ext = p.suffix.lower()
    if ext == ".pcd":
        return write_pcd(p, cloud)
    if ext == ".ply":
        return write_ply(p, cloud)
    raise CloudError(f"{p}: cannot write cloud format '{ext or p.name}'; known: .pcd, .ply")


# --------------------------------------------------------------------------- PCD

_PCD_TYPES = {("F", 4): "<f4", ("F", 8): "<f8", ("U", 1): "u1", ("U", 2): "<u2", ("U", 4): "<u4",
              ("U", 8): "<u8", ("I", 1): "i1", ("I", 2): "<i2", ("I", 4): "<i4", ("I", 8): "<i8"}


def _lzf_decompress(data: bytes, out_len: int) -> bytes:
    """Decompress LZF (liblzf format, as PCL's binary_compressed uses)."""
    out = bytearray(out_len)
    i = o = 0
    n = len(data)
    try:
        while i < n:
            ctrl = data[i]
            i += 1
            if ctrl < 32:  # literal run of ctrl+1 bytes
                length = ctrl + 1
                if o + length > out_len or i + length > n:
                    raise CloudError("corrupt LZF data (literal run overflows)")
                out[o:o + length] = data[i:i + length]
                i += length
                o += length
                continue
            length = ctrl >> 5
            ref = o - ((ctrl & 0x1F) << 8) - 1
            if length == 7:
                length += data[i]
                i += 1
            ref -= data[i]
            i += 1
            length += 2
            if ref < 0 or o + length > out_len:
                raise CloudError("corrupt LZF data (back reference out of range)")
            if ref + length <= o:
                out[o:o + length] = out[ref:ref + length]
                o += length
            else:  # overlapping copy repeats the pattern byte by byte
                for _ in range(length):
                    out[o] = out[ref]
                    o += 1
                    ref += 1
    except IndexError:
        raise CloudError("corrupt LZF data (truncated)") from None
    if o != out_len:
        raise CloudError(f"corrupt LZF data ({o} bytes decoded, header says {out_len})")
    return bytes(out)


def _parse_pcd_header(raw: bytes, name: str) -> tuple[dict[str, list[str]], int]:
    header: dict[str, list[str]] = {}
    pos = 0
    for _ in range(64):
        end = raw.find(b"\n", pos)
        if end < 0:
            break
        try:
            line = raw[pos:end].decode("ascii").strip()
        except UnicodeDecodeError:
            raise CloudError(f"{name}: not a PCD file (binary junk in the header)") from None
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *vals = line.split()
        header[key.upper()] = vals
        if key.upper() == "DATA":
            return header, pos
    raise CloudError(f"{name}: not a PCD file (no DATA line in the header)")


def read_pcd_fields(path: str | os.PathLike[str]) -> tuple[dict[str, np.ndarray], int, int]:
    """Every field of a PCD file (first element of each), in file order: (name -> (N,) column,
    width, height). Extra fields (a ground-truth `label`) are kept here and dropped by `read_pcd`."""
    p = Path(path)
    raw = p.read_bytes()
    h, pos = _parse_pcd_header(raw, str(p))
    try:
        fields = [f.lower() for f in h["FIELDS"]]
        sizes = [int(s) for s in h.get("SIZE", ["4"] * len(fields))]
        types = [t.upper() for t in h.get("TYPE", ["F"] * len(fields))]
        counts = [int(c) for c in h.get("COUNT", ["1"] * len(fields))]
        width = int(h.get("WIDTH", ["0"])[0])
        height = int(h.get("HEIGHT", ["1"])[0])
        npts = int(h.get("POINTS", [str(width * height)])[0])
        kind = h["DATA"][0].lower()
    except (KeyError, ValueError, IndexError) as err:
        raise CloudError(f"{p}: malformed PCD header ({err})") from None
    if not (len(fields) == len(sizes) == len(types) == len(counts)):
        raise CloudError(f"{p}: malformed PCD header (FIELDS/SIZE/TYPE/COUNT lengths differ)")
    if not {"x", "y", "z"} <= set(fields):
        raise CloudError(f"{p}: PCD has no x y z fields (fields: {' '.join(fields)})")
    if npts > MAX_POINTS:
        raise CloudError(f"{p}: cloud has {npts:,} points; at most {MAX_POINTS:,} are accepted")
    if npts <= 0:
        raise CloudError(f"{p}: cloud is empty (0 points)")
    try:
        dtypes = [np.dtype(_PCD_TYPES[(t, s)]) for t, s in zip(types, sizes, strict=True)]
    except KeyError as err:
        raise CloudError(f"{p}: unsupported PCD field type {err}") from None
    cols: dict[str, np.ndarray] = {}
    body = raw[pos:]
    if kind == "ascii":
        try:
            text = body.decode("ascii")
            table = np.loadtxt(_io.StringIO(text), dtype=np.float64, ndmin=2) if text.strip() else np.zeros((0, sum(counts)))
        except (UnicodeDecodeError, ValueError) as err:
            raise CloudError(f"{p}: malformed ascii PCD data ({err})") from None
        if table.shape[0] < npts or table.shape[1] < sum(counts):
            raise CloudError(f"{p}: ascii PCD has {table.shape[0]} rows, header says {npts}")
        off = 0
        for f, c, dt in zip(fields, counts, dtypes, strict=True):
            col = table[:npts, off]
            # packed rgb written as a float's decimal text: reinterpret the float32 bits
            cols[f] = col.astype(np.float32).view(np.uint32) if f in ("rgb", "rgba") and dt.kind == "f" else col.astype(dt)
            off += c
    elif kind == "binary":
        rec = np.dtype([(f"{f}_{k}", dt, (c,)) for k, (f, dt, c) in enumerate(zip(fields, dtypes, counts, strict=True))])
        if len(body) < rec.itemsize * npts:
            raise CloudError(f"{p}: binary PCD is truncated ({len(body)} bytes, need {rec.itemsize * npts})")
        arr = np.frombuffer(body, dtype=rec, count=npts)
        for k, f in enumerate(fields):
            cols[f] = arr[f"{f}_{k}"][:, 0]
    elif kind == "binary_compressed":
        if len(body) < 8:
            raise CloudError(f"{p}: binary_compressed PCD is truncated")
        csize, usize = struct.unpack("<II", body[:8])
        need = sum(s * c for s, c in zip(sizes, counts, strict=True)) * npts
        if usize != need or csize > len(body) - 8:
            raise CloudError(f"{p}: binary_compressed PCD sizes disagree with the header")
        data = _lzf_decompress(body[8:8 + csize], usize)
        off = 0
        for f, dt, c in zip(fields, dtypes, counts, strict=True):  # column-major: field by field
            n = dt.itemsize * c * npts
            cols[f] = np.frombuffer(data[off:off + n], dtype=dt).reshape(npts, c)[:, 0]
            off += n
    else:
        raise CloudError(f"{p}: unknown PCD DATA kind '{kind}'; known: ascii, binary, binary_compressed")
    return cols, width, height


def read_pcd(path: str | os.PathLike[str]) -> np.ndarray:
    """Read a PCD file (v0.5-0.7; ascii, binary or binary_compressed; rgb/rgba packed)."""
    p = Path(path)
    cols, width, height = read_pcd_fields(p)
    npts = len(cols["x"])
    xyz = np.stack([cols["x"], cols["y"], cols["z"]], axis=1).astype(np.float64)
    out = xyz
    packed = cols.get("rgb", cols.get("rgba"))
    if packed is not None:
        u = packed.view(np.uint32) if packed.dtype.kind == "f" and packed.dtype.itemsize == 4 else packed.astype(np.uint32)
        rgb = np.stack([(u >> 16) & 255, (u >> 8) & 255, u & 255], axis=1).astype(np.float64) / 255.0
        out = np.hstack([xyz, rgb])
    as_points(out)  # raise on all-NaN
    if height > 1 and width * height == npts:
        return out.reshape(height, width, out.shape[1])
    return out[np.isfinite(out).all(axis=1)]


def write_pcd(path: str | os.PathLike[str], cloud: Cloud) -> Path:
    """Write a binary PCD (x y z [rgb packed float]); organized arrays keep WIDTH/HEIGHT and NaNs."""
    if is_organized(cloud):
        arr = np.asarray(cloud, dtype=np.float64)
        as_points(arr)  # validates size / not all NaN
        height, width = arr.shape[:2]
        flat = arr.reshape(-1, arr.shape[-1])
    else:
        xyz, rgb = as_points(cloud)
        flat = xyz if rgb is None else np.hstack([xyz, rgb])
        height, width = 1, flat.shape[0]
    n = flat.shape[0]
    has_rgb = flat.shape[1] == 6
    if has_rgb:
        rgb8 = np.clip(np.nan_to_num(flat[:, 3:6]) * 255.0 + 0.5, 0, 255).astype(np.uint32)
        packed = ((rgb8[:, 0] << 16) | (rgb8[:, 1] << 8) | rgb8[:, 2]).view(np.float32)
        rec = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("rgb", "<f4")])
        rec["rgb"] = packed
    else:
        rec = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
    rec["x"], rec["y"], rec["z"] = flat[:, 0], flat[:, 1], flat[:, 2]
    fields = "x y z rgb" if has_rgb else "x y z"
    k = 4 if has_rgb else 3
    header = (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
        f"FIELDS {fields}\nSIZE {' '.join(['4'] * k)}\nTYPE {' '.join(['F'] * k)}\n"
        f"COUNT {' '.join(['1'] * k)}\nWIDTH {width}\nHEIGHT {height}\n"
        f"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA binary\n"
    )
    return write_atomic(path, header.encode("ascii") + rec.tobytes())


# --------------------------------------------------------------------------- PLY


_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
              "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
              "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


def read_ply(path: str | os.PathLike[str]) -> np.ndarray:
    """Read the vertices (and colours) of a PLY file (ascii or binary) as an (N,3|6) cloud."""
    p = Path(path)
    raw = p.read_bytes()
    if raw[:4] not in (b"ply\n", b"ply\r"):
        raise CloudError(f"{p}: not a PLY file (no 'ply' magic line)")
    end = raw.find(b"end_header")
    if end < 0:
        raise CloudError(f"{p}: malformed PLY (no end_header)")
    body_start = raw.find(b"\n", end) + 1
    try:
        lines = raw[:end].decode("ascii").splitlines()
    except UnicodeDecodeError:
        raise CloudError(f"{p}: malformed PLY header (binary junk)") from None
    fmt = ""
    elements: list[tuple[str, int, list[tuple[str, str | None]]]] = []
    try:
        for line in lines[1:]:
            tok = line.split()
            if not tok or tok[0] in ("comment", "obj_info"):
                continue
            if tok[0] == "format":
                fmt = tok[1]
            elif tok[0] == "element":
                elements.append((tok[1], int(tok[2]), []))
            elif tok[0] == "property":
                if tok[1] == "list":
                    elements[-1][2].append((tok[-1], None))
                else:
                    elements[-1][2].append((tok[2], _PLY_TYPES[tok[1]]))
    except (IndexError, ValueError, KeyError) as err:
        raise CloudError(f"{p}: malformed PLY header ({err})") from None
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise CloudError(f"{p}: unknown PLY format '{fmt}'; known: ascii, binary_little_endian, binary_big_endian")
    if not any(e[0] == "vertex" for e in elements):
        raise CloudError(f"{p}: PLY has no vertex element")
    _, n, props = next(e for e in elements if e[0] == "vertex")
    names = [name for name, _ in props]
    if not {"x", "y", "z"} <= set(names):
        raise CloudError(f"{p}: PLY vertices need x y z properties (have: {' '.join(names)})")
    if n > MAX_POINTS:
        raise CloudError(f"{p}: cloud has {n:,} points; at most {MAX_POINTS:,} are accepted")
    if elements[0][0] != "vertex" or any(t is None for _, t in props):
        return _read_ply_open3d(p)  # unusual layouts: open3d's reader walks every element
    if n > MAX_POINTS:
        raise CloudError(f"{p}: cloud has {n:,} points; at most {MAX_POINTS:,} are accepted")
    if n == 0:
        raise CloudError(f"{p}: cloud is empty (0 points)")
    body = raw[body_start:]
    if fmt == "ascii":
        try:
            table = np.loadtxt(_io.StringIO(body.decode("ascii")), dtype=np.float64, ndmin=2, max_rows=n)
        except (UnicodeDecodeError, ValueError) as err:
            raise CloudError(f"{p}: malformed ascii PLY data ({err})") from None
        if table.shape[0] < n or table.shape[1] < len(names):
            raise CloudError(f"{p}: ascii PLY has {table.shape[0]} vertex rows, header says {n}")
        col = {name: table[:, k] for k, name in enumerate(names)}
        kinds = {name: np.dtype(t).kind for name, t in props if t is not None}
    else:
        order = "<" if fmt == "binary_little_endian" else ">"
        rec = np.dtype([(name, order + str(t)) for name, t in props])
        if len(body) < rec.itemsize * n:
            raise CloudError(f"{p}: binary PLY is truncated ({len(body)} bytes, {n} vertices need {rec.itemsize * n})")
        arr = np.frombuffer(body, dtype=rec, count=n)
        col = {name: arr[name].astype(np.float64) for name in names}
        kinds = {name: rec[name].kind for name in names}
    xyz = np.stack([col["x"], col["y"], col["z"]], axis=1)
    cnames = next((c for c in (("red", "green", "blue"), ("r", "g", "b"), ("diffuse_red", "diffuse_green", "diffuse_blue"))
                   if set(c) <= set(names)), None)
    out = xyz
    if cnames is not None:
        rgb = np.stack([col[c] for c in cnames], axis=1)
        if kinds[cnames[0]] in "iu":
            rgb = rgb / (65535.0 if rgb.max(initial=0) > 255 else 255.0)
        out = np.hstack([xyz, np.clip(rgb, 0.0, 1.0)])
    xyz_f, rgb_f = as_points(out)
    return xyz_f if rgb_f is None else np.hstack([xyz_f, rgb_f])


def _read_ply_open3d(p: Path) -> np.ndarray:
    import open3d as o3d

    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        pcd = o3d.io.read_point_cloud(p, format="ply", remove_nan_points=False, remove_infinite_points=False)
    if len(pcd.points) == 0:
        raise CloudError(f"{p}: PLY holds no readable vertices (empty or malformed)")
    xyz, rgb = as_points(pcd)
    return xyz if rgb is None else np.hstack([xyz, rgb])


def write_ply(path: str | os.PathLike[str], cloud: Cloud) -> Path:
    """Write the finite points of ``cloud`` as a binary little-endian PLY (colours as uchar)."""
    xyz, rgb = as_points(cloud)
    n = xyz.shape[0]
    props = "property float x\nproperty float y\nproperty float z\n"
    if rgb is not None:
        props += "property uchar red\nproperty uchar green\nproperty uchar blue\n"
        rec = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1")])
        c8 = np.clip(rgb * 255.0 + 0.5, 0, 255).astype(np.uint8)
        rec["r"], rec["g"], rec["b"] = c8[:, 0], c8[:, 1], c8[:, 2]
    else:
        rec = np.zeros(n, dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4")])
    rec["x"], rec["y"], rec["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    header = f"ply\nformat binary_little_endian 1.0\ncomment PAD\nelement vertex {n}\n{props}end_header\n"
    return write_atomic(path, header.encode("ascii") + rec.tobytes())


# --------------------------------------------------------------------------- depth images


def _find(folder: Path, names: tuple[str, ...]) -> Path | None:
    for name in names:
        if (folder / name).is_file():
            return folder / name
    return None


def _read_png(path: Path) -> np.ndarray:
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            return np.array(im)
    except (UnidentifiedImageError, OSError, ValueError) as err:
        raise CloudError(f"{path}: not a readable PNG image ({err})") from None


def read_depth_folder(folder: str | os.PathLike[str]) -> np.ndarray:
    """Read ``depth.png`` (16-bit), optional ``color.png`` and ``intrinsics.json`` -> (H,W,3|6) cloud."""
    d = Path(folder)
    ipath = d / "intrinsics.json"
    dpath = _find(d, DEPTH_NAMES)
    if dpath is None or not ipath.is_file():
        raise CloudError(f"{d}: a depth-image folder needs depth.png and intrinsics.json")
    try:
        intr = Intrinsics.from_dict(json.loads(ipath.read_text()))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise CloudError(f"{ipath}: not valid JSON ({err})") from None
    depth_raw = _read_png(dpath)
    if depth_raw.ndim != 2 or depth_raw.dtype not in (np.uint16, np.int32, np.uint32):
        raise CloudError(f"{dpath}: depth must be a single-channel 16-bit PNG (got {depth_raw.dtype}, shape {depth_raw.shape})")
    if depth_raw.shape != (intr.height, intr.width):
        raise CloudError(f"{dpath}: image is {depth_raw.shape[1]}x{depth_raw.shape[0]}, intrinsics say {intr.width}x{intr.height}")
    depth = depth_raw.astype(np.float64) / intr.depth_scale
    cpath = _find(d, COLOR_NAMES)
    color = _read_png(cpath) if cpath is not None else None
    cloud = depth_to_cloud(depth, intr, color)
    as_points(cloud)
    return cloud


def write_depth_folder(
    folder: str | os.PathLike[str], depth_m: np.ndarray, intrinsics: Intrinsics, color: np.ndarray | None = None
) -> Path:
    """Write ``depth.png`` (uint16, depth_m * depth_scale; 0 = missing), ``color.png``, ``intrinsics.json``."""
    from PIL import Image

    d = Path(folder)
    depth = np.asarray(depth_m, dtype=np.float64)
    raw = np.where(np.isfinite(depth) & (depth > 0), np.round(depth * intrinsics.depth_scale), 0)
    buf = _io.BytesIO()
    Image.fromarray(np.clip(raw, 0, 65535).astype(np.uint16)).save(buf, format="PNG")
    write_atomic(d / "depth.png", buf.getvalue())
    if color is not None:
        col = np.asarray(color)
        if not np.issubdtype(col.dtype, np.integer):
            col = np.clip(np.nan_to_num(col) * 255.0 + 0.5, 0, 255)
        buf = _io.BytesIO()
        Image.fromarray(col.astype(np.uint8)[..., :3]).save(buf, format="PNG")
        write_atomic(d / "color.png", buf.getvalue())
    write_atomic(d / "intrinsics.json", json.dumps(intrinsics.to_dict(), indent=2) + "\n")
    return d
