"""The parts catalogue: one TOML table per object, read with tomllib and numpy only.

Every length is in metres and every frame is given as ``{pos = [x, y, z], euler_deg = [psi,
theta, phi]}`` (Eq. 15: R = Rz(phi) Ry(theta) Rx(psi)), the pose of that frame in the object's
model frame. Geometry is a union of primitives minus the ones marked ``subtract`` (holes), or a
mesh file (PLY/OBJ/STL) relative to the TOML file. See docs/domains.md for the file format.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from domains.errors import CatalogueError
from domains.se3 import axis_angle_to_matrix, euler_to_matrix, make_T
from domains.vocabulary import ACTIONS, NAME_RE, TOOL_FOR_ACTION

#: The catalogue shipped with PAD: the paper's eleven objects (Fig. 11).
DEFAULT_CATALOGUE = Path(__file__).resolve().parent / "assembly" / "objects.toml"

KINDS = ("part", "tool")
#: shape -> names of its dimensions (metres): box full extents; cylinder and hexagonal prism
#: (corner on local +x) radius (circumradius for the prism) and height, axis = local z.
SHAPES: dict[str, tuple[str, ...]] = {
    "box": ("size",),
    "cylinder": ("radius", "height"),
    "hexprism": ("radius", "height"),
}
MESH_SUFFIXES = (".ply", ".obj", ".stl")

_OBJECT_KEYS = (
    "kind", "description", "color", "mass", "density", "symmetry", "templates", "marker",
    "grasps", "tip", "actions", "primitives", "mesh", "mesh_scale", "thread_pitch",
)
_PRIMITIVE_KEYS = ("shape", "size", "radius", "height", "pos", "euler_deg", "subtract", "color")
_FRAME_KEYS = ("pos", "euler_deg")
_SYMMETRY_KEYS = ("axis", "order", "point")
_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}
#: Grid step (m) of the volume integration used when an object gives a density, not a mass.
VOLUME_STEP = 0.001


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


@dataclass(frozen=True)
class Symmetry:
    """Rotational symmetry: `order`-fold about `axis` through `point` (model frame, m); order 1 = none."""

    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    order: int = 1
    point: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def is_none(self) -> bool:
        """True when the object has no rotational symmetry."""
        return self.order <= 1

    def rotations(self) -> list[np.ndarray]:
        """The `order` (4, 4) rigid motions of the model frame that map the object onto itself."""
        a = np.asarray(self.axis, dtype=np.float64)
        p = np.asarray(self.point, dtype=np.float64)
        out = []
        for k in range(max(1, self.order)):
            R = axis_angle_to_matrix(a, 2.0 * math.pi * k / max(1, self.order))
            out.append(make_T(R, p - R @ p))
        return out


NO_SYMMETRY = Symmetry()


@dataclass(frozen=True, eq=False)
class Primitive:
    """One solid (or hole, `subtract`) of an object's geometry, in its model frame.

    shape: "box" | "cylinder" | "hexprism". size: box (sx, sy, sz) full extents; cylinder and
    hexprism (radius, height), m, axis = local z, prism corner on local +x. T: (4, 4) pose of
    the primitive's centre in the model frame. color: RGB in [0, 1] or None (object colour).
    """

    shape: str
    size: tuple[float, ...]
    T: np.ndarray
    subtract: bool = False
    color: tuple[float, float, float] | None = None

    @property
    def half_size(self) -> tuple[float, ...]:
        """MuJoCo-style size: box half extents; cylinder/hexprism (radius, half height)."""
        if self.shape == "box":
            return tuple(s / 2.0 for s in self.size)
        return (self.size[0], self.size[1] / 2.0)

    @property
    def volume(self) -> float:
        """Volume (m^3) of the primitive alone."""
        if self.shape == "box":
            return float(np.prod(self.size))
        r, h = self.size
        if self.shape == "cylinder":
            return math.pi * r * r * h
        return 1.5 * math.sqrt(3.0) * r * r * h

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: which of the (N, 3) model-frame points (m) lie inside the primitive."""
        P = (np.asarray(points, dtype=np.float64) - self.T[:3, 3]) @ self.T[:3, :3]
        if self.shape == "box":
            return np.all(np.abs(P) <= np.asarray(self.size) / 2.0 + 1e-12, axis=1)
        r, h = self.size
        inside_z = np.abs(P[:, 2]) <= h / 2.0 + 1e-12
        if self.shape == "cylinder":
            return inside_z & (P[:, 0] ** 2 + P[:, 1] ** 2 <= r * r + 1e-15)
        inner = r * math.cos(math.pi / 6.0)  # flats face the 30, 90, 150 degree directions
        ok = inside_z
        for ang in (math.pi / 6.0, math.pi / 2.0, 5.0 * math.pi / 6.0):
            ok = ok & (np.abs(P[:, 0] * math.cos(ang) + P[:, 1] * math.sin(ang)) <= inner + 1e-12)
        return ok

    def corners(self) -> np.ndarray:
        """(8, 3) corners of the primitive's bounding box, in the model frame (m)."""
        if self.shape == "box":
            hx, hy, hz = (s / 2.0 for s in self.size)
        else:
            hx = hy = self.size[0]
            hz = self.size[1] / 2.0
        c = np.array([[sx * hx, sy * hy, sz * hz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return c @ self.T[:3, :3].T + self.T[:3, 3]


@dataclass(frozen=True, eq=False)
class ObjectSpec:
    """One catalogue object: a part or a tool with its frames and geometry (SI units).

    color: RGB in [0, 1]; mass: kg; templates: recognition templates to capture (paper 3.2);
    marker_T: (4, 4) pose of the AR marker in the model frame (T_r2a / T_p2a of Eq. 26);
    grasps: (4, 4) gripper poses in the model frame (z = approach direction, x = finger
    closing direction); primitives: the geometry; mesh: a mesh file instead of / beside it;
    tip_T: (4, 4) working point of a tool (hammer face, blade tip) or None; actions: the
    actions a tool serves; thread_pitch: advance (m) per full turn of a threaded part, or None.
    """

    id: str
    kind: str
    color: tuple[float, float, float]
    mass: float
    symmetry: Symmetry
    templates: int
    marker_T: np.ndarray
    grasps: tuple[np.ndarray, ...]
    primitives: tuple[Primitive, ...]
    mesh: Path | None = None
    mesh_scale: float = 1.0
    tip_T: np.ndarray | None = None
    actions: tuple[str, ...] = ()
    description: str = ""
    source: Path | None = None
    thread_pitch: float | None = None

    @property
    def solids(self) -> tuple[Primitive, ...]:
        """The additive primitives."""
        return tuple(p for p in self.primitives if not p.subtract)

    @property
    def holes(self) -> tuple[Primitive, ...]:
        """The subtracted primitives (holes, slots)."""
        return tuple(p for p in self.primitives if p.subtract)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(min (3,), max (3,)) of the solids' bounding boxes in the model frame (m)."""
        if not self.solids:
            raise CatalogueError(f"{self.id}: has no primitives (mesh only); bounds need the mesh")
        pts = np.vstack([p.corners() for p in self.solids])
        return pts.min(axis=0), pts.max(axis=0)

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: model-frame points (N, 3) inside the union of solids and outside every hole."""
        P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        inside = np.zeros(len(P), dtype=bool)
        for s in self.solids:
            inside |= s.contains(P)
        for h in self.holes:
            inside &= ~h.contains(P)
        return inside

    def volume(self, step: float = VOLUME_STEP) -> float:
        """Volume (m^3) of solids minus holes, integrated on a regular grid of `step` (m)."""
        lo, hi = self.bounds()
        axes = [np.arange(a + step / 2.0, b, step) for a, b in zip(lo, hi, strict=True)]
        n = 0
        # Slab by slab along x to bound memory.
        yy, zz = np.meshgrid(axes[1], axes[2], indexing="ij")
        yz = np.column_stack([yy.ravel(), zz.ravel()])
        for x in axes[0]:
            P = np.column_stack([np.full(len(yz), x), yz])
            n += int(np.count_nonzero(self.contains(P)))
        return n * step**3


def symmetry_rotations(spec: ObjectSpec) -> list[np.ndarray]:
    """The (4, 4) model-frame motions mapping `spec` onto itself (identity first; [I] if none)."""
    return spec.symmetry.rotations()


@dataclass(frozen=True)
class Catalogue:
    """Objects by id, with the files they were read from (later files override earlier ones)."""

    objects: Mapping[str, ObjectSpec]
    sources: tuple[Path, ...] = field(default=())

    def get(self, object_id: str) -> ObjectSpec:
        """The object with this id; CatalogueError listing the known ids otherwise."""
        try:
            return self.objects[object_id]
        except KeyError:
            raise CatalogueError(
                f"unknown object '{object_id}'; known: {', '.join(sorted(self.objects))}"
            ) from None

    def ids(self) -> list[str]:
        """Every id, in file order."""
        return list(self.objects)

    def parts(self) -> list[ObjectSpec]:
        """The parts, in file order."""
        return [o for o in self.objects.values() if o.kind == "part"]

    def tools(self) -> list[ObjectSpec]:
        """The tools, in file order."""
        return [o for o in self.objects.values() if o.kind == "tool"]

    def tool_for(self, action: str) -> list[ObjectSpec]:
        """The tools that serve `action`."""
        return [o for o in self.tools() if action in o.actions]

    def merged(self, other: Catalogue) -> Catalogue:
        """This catalogue with `other`'s objects added; an id in both takes `other`'s table."""
        objs = dict(self.objects)
        objs.update(other.objects)
        return Catalogue(objs, self.sources + other.sources)

    def __contains__(self, object_id: object) -> bool:
        return object_id in self.objects

    def __iter__(self) -> Iterator[ObjectSpec]:
        return iter(self.objects.values())

    def __len__(self) -> int:
        return len(self.objects)


def load_catalogue(
    path: str | Path | Sequence[str | Path] | None = None, *, include_default: bool = True
) -> Catalogue:
    """The bundled catalogue, merged with the user file(s) `path` (user tables override by id).

    include_default=False reads only the given file(s).
    """
    paths: list[Path] = []
    if include_default:
        paths.append(DEFAULT_CATALOGUE)
    if path is not None:
        extra = [path] if isinstance(path, (str, Path)) else list(path)
        paths.extend(Path(p) for p in extra)
    if not paths:
        raise CatalogueError("no catalogue file given")
    cat = Catalogue({}, ())
    seen: set[Path] = set()
    for p in paths:
        key = p.resolve()
        if key in seen:  # the bundled file named again: read once
            continue
        seen.add(key)
        cat = cat.merged(read_catalogue(p))
    return cat


def read_catalogue(path: str | Path) -> Catalogue:
    """Read one catalogue TOML file; CatalogueError `file: error: ...` on any problem."""
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise CatalogueError(f"{p}: error: no such file") from None
    except IsADirectoryError:
        raise CatalogueError(f"{p}: error: is a folder, not a TOML file") from None
    except OSError as e:
        raise CatalogueError(f"{p}: error: cannot read: {e.strerror}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise CatalogueError(f"{p}: error: not a UTF-8 text file") from None
    return parse_catalogue(text, source=p)


def parse_catalogue(text: str, *, source: str | Path = "<string>") -> Catalogue:
    """Parse catalogue TOML text; mesh paths are relative to `source`'s folder."""
    src = Path(source)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise CatalogueError(f"{src}: error: invalid TOML: {e}") from None
    objects: dict[str, ObjectSpec] = {}
    for key, value in data.items():
        if key == "format":
            if value != "pad.catalogue/1":
                _fail(src, "format", f"unknown format {value!r}; known: 'pad.catalogue/1'")
            continue
        if not isinstance(value, dict):
            _fail(src, key, "expected a table [" + key + "] describing an object (or the key 'format')")
        if not NAME_RE.match(key):
            _fail(src, key, "object ids must be lower-case letters, digits, '-' or '_', starting with a letter")
        objects[key] = _object(src, key, value)
    if not objects:
        raise CatalogueError(f"{src}: error: no objects defined")
    return Catalogue(objects, (src,))


# ---------------------------------------------------------------------------------------------
# Field readers. Each takes the file, the dotted location and the raw TOML value.


def _fail(src: Path, where: str, msg: str) -> NoReturn:
    raise CatalogueError(f"{src}: error: {where}: {msg}")


def _check_keys(src: Path, where: str, table: Mapping[str, Any], known: Iterable[str]) -> None:
    known = tuple(known)
    for k in table:
        if k not in known:
            _fail(src, f"{where}.{k}", f"unknown key; known: {', '.join(known)}")


def _number(src: Path, where: str, v: Any, *, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        _fail(src, where, f"expected a number; got {v!r}")
    if positive and v <= 0:
        _fail(src, where, f"must be > 0; got {v!r}")
    return float(v)


def _vector(src: Path, where: str, v: Any, n: int, *, positive: bool = False) -> tuple[float, ...]:
    if not isinstance(v, list) or len(v) != n:
        _fail(src, where, f"expected a list of {n} numbers; got {v!r}")
    return tuple(_number(src, f"{where}[{i}]", x, positive=positive) for i, x in enumerate(v))


def _color(src: Path, where: str, v: Any) -> tuple[float, float, float]:
    c = _vector(src, where, v, 3)
    if any(x < 0.0 or x > 1.0 for x in c):
        _fail(src, where, f"RGB components must be in [0, 1]; got {list(c)}")
    return (c[0], c[1], c[2])


def _frame(src: Path, where: str, v: Any) -> np.ndarray:
    if not isinstance(v, dict):
        _fail(src, where, "expected a frame table {pos = [x, y, z], euler_deg = [psi, theta, phi]}")
    _check_keys(src, where, v, _FRAME_KEYS)
    pos = _vector(src, f"{where}.pos", v.get("pos", [0.0, 0.0, 0.0]), 3)
    eul = _vector(src, f"{where}.euler_deg", v.get("euler_deg", [0.0, 0.0, 0.0]), 3)
    return make_T(euler_to_matrix(*(math.radians(a) for a in eul)), pos)


def _symmetry(src: Path, where: str, v: Any) -> Symmetry:
    if v == "none":
        return NO_SYMMETRY
    if not isinstance(v, dict):
        _fail(src, where, f"expected \"none\" or {{axis = \"z\", order = N}}; got {v!r}")
    _check_keys(src, where, v, _SYMMETRY_KEYS)
    if "axis" not in v or "order" not in v:
        _fail(src, where, "needs both 'axis' and 'order'")
    ax = v["axis"]
    if isinstance(ax, str):
        if ax not in _AXES:
            _fail(src, f"{where}.axis", f"unknown axis '{ax}'; known: x, y, z or a list of 3 numbers")
        axis = _AXES[ax]
    else:
        a = _vector(src, f"{where}.axis", ax, 3)
        n = math.sqrt(sum(x * x for x in a))
        if n == 0.0:
            _fail(src, f"{where}.axis", "must be non-zero")
        axis = (a[0] / n, a[1] / n, a[2] / n)
    order = v["order"]
    if isinstance(order, bool) or not isinstance(order, int) or order < 1:
        _fail(src, f"{where}.order", f"expected an integer >= 1; got {order!r}")
    pt = _vector(src, f"{where}.point", v.get("point", [0.0, 0.0, 0.0]), 3)
    return Symmetry(axis, order, (pt[0], pt[1], pt[2]))


def _primitive(src: Path, where: str, v: Any) -> Primitive:
    if not isinstance(v, dict):
        _fail(src, where, "expected a table with a 'shape'")
    _check_keys(src, where, v, _PRIMITIVE_KEYS)
    shape = v.get("shape")
    if shape not in SHAPES:
        _fail(src, f"{where}.shape", f"unknown shape {shape!r}; known: {', '.join(SHAPES)}")
    needed = SHAPES[shape]
    for k in ("size", "radius", "height"):
        if k in v and k not in needed:
            _fail(src, f"{where}.{k}", f"a {shape} takes {', '.join(needed)}, not {k}")
    for k in needed:
        if k not in v:
            _fail(src, where, f"a {shape} needs '{k}'")
    if shape == "box":
        size = _vector(src, f"{where}.size", v["size"], 3, positive=True)
    else:
        size = (
            _number(src, f"{where}.radius", v["radius"], positive=True),
            _number(src, f"{where}.height", v["height"], positive=True),
        )
    sub = v.get("subtract", False)
    if not isinstance(sub, bool):
        _fail(src, f"{where}.subtract", f"expected true or false; got {sub!r}")
    color = _color(src, f"{where}.color", v["color"]) if "color" in v else None
    T = _frame(src, where, {k: v[k] for k in _FRAME_KEYS if k in v})
    return Primitive(shape, size, _frozen(T), sub, color)


def _object(src: Path, oid: str, v: dict[str, Any]) -> ObjectSpec:
    _check_keys(src, oid, v, _OBJECT_KEYS)
    kind = v.get("kind")
    if kind not in KINDS:
        _fail(src, f"{oid}.kind", f"expected one of {', '.join(KINDS)}; got {kind!r}")
    if "color" not in v:
        _fail(src, oid, "needs 'color' (RGB in [0, 1])")
    color = _color(src, f"{oid}.color", v["color"])
    desc = v.get("description", "")
    if not isinstance(desc, str):
        _fail(src, f"{oid}.description", "expected a string")
    symmetry = _symmetry(src, f"{oid}.symmetry", v.get("symmetry", "none"))
    default_templates = 4 if symmetry.is_none else 2
    templates = v.get("templates", default_templates)
    if isinstance(templates, bool) or not isinstance(templates, int) or templates < 1:
        _fail(src, f"{oid}.templates", f"expected an integer >= 1; got {templates!r}")
    marker = _frame(src, f"{oid}.marker", v.get("marker", {}))
    grasps_raw = v.get("grasps", [])
    if not isinstance(grasps_raw, list):
        _fail(src, f"{oid}.grasps", "expected a list of frames")
    grasps = tuple(_frozen(_frame(src, f"{oid}.grasps[{i}]", g)) for i, g in enumerate(grasps_raw))
    tip = _frozen(_frame(src, f"{oid}.tip", v["tip"])) if "tip" in v else None
    prims_raw = v.get("primitives", [])
    if not isinstance(prims_raw, list):
        _fail(src, f"{oid}.primitives", "expected an array of tables [[<id>.primitives]]")
    prims = tuple(_primitive(src, f"{oid}.primitives[{i}]", p) for i, p in enumerate(prims_raw))
    if prims and all(p.subtract for p in prims):
        _fail(src, f"{oid}.primitives", "every primitive is subtracted: nothing is left")
    mesh: Path | None = None
    if "mesh" in v:
        m = v["mesh"]
        if not isinstance(m, str) or not m:
            _fail(src, f"{oid}.mesh", "expected a file name")
        mesh = (src.parent / m).resolve()
        if mesh.suffix.lower() not in MESH_SUFFIXES:
            _fail(src, f"{oid}.mesh", f"unsupported mesh format '{mesh.suffix}'; known: {', '.join(MESH_SUFFIXES)}")
        if not mesh.is_file():
            _fail(src, f"{oid}.mesh", f"no such file {mesh}")
    scale = _number(src, f"{oid}.mesh_scale", v.get("mesh_scale", 1.0), positive=True)
    if not prims and mesh is None:
        _fail(src, oid, "needs geometry: [[" + oid + ".primitives]] or mesh = \"file.ply\"")
    actions_raw = v.get("actions", [])
    if not isinstance(actions_raw, list) or not all(isinstance(a, str) for a in actions_raw):
        _fail(src, f"{oid}.actions", "expected a list of action names")
    for a in actions_raw:
        if a not in ACTIONS:
            _fail(src, f"{oid}.actions", f"unknown action '{a}'; known: {', '.join(ACTIONS)}")
    if actions_raw and kind != "tool":
        _fail(src, f"{oid}.actions", "only tools serve actions")
    actions = tuple(actions_raw) or tuple(a for a, t in TOOL_FOR_ACTION.items() if t == oid and kind == "tool")
    pitch = (
        _number(src, f"{oid}.thread_pitch", v["thread_pitch"], positive=True) if "thread_pitch" in v else None
    )
    has_mass, has_density = "mass" in v, "density" in v
    if has_mass and has_density:
        _fail(src, oid, "give 'mass' (kg) or 'density' (kg/m^3), not both")
    spec = ObjectSpec(
        id=oid, kind=kind, color=color, mass=0.0, symmetry=symmetry, templates=templates,
        marker_T=_frozen(marker), grasps=grasps, primitives=prims, mesh=mesh, mesh_scale=scale,
        tip_T=tip, actions=actions, description=desc, source=src, thread_pitch=pitch,
    )
    if has_mass:
        mass = _number(src, f"{oid}.mass", v["mass"], positive=True)
    elif has_density:
        density = _number(src, f"{oid}.density", v["density"], positive=True)
        if not prims:
            _fail(src, f"{oid}.density", "a mesh-only object needs 'mass' (kg)")
        mass = density * spec.volume()
    else:
        _fail(src, oid, "needs 'mass' (kg) or 'density' (kg/m^3)")
    return dataclasses.replace(spec, mass=float(mass))
