"""Reading, validating and writing a demonstration folder's files (``meta.json`` through ``meta``)."""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from domains.errors import DemoFolderError
from domains.files import write_atomic
from perception.demofolder._fields import load_json
from perception.demofolder.meta import META, SKELETON_FILES, DemoMeta, View, state_file, view_file

if TYPE_CHECKING:
    from perception.skeleton import SkeletonStream

_STEP_RE = re.compile(r"^step_([1-9][0-9]*)\.ply$")


@dataclass(frozen=True, eq=False)
class DemoFolder:
    """A validated demonstration folder: its meta.json and the files it holds (no cloud loaded)."""

    path: Path
    meta: DemoMeta
    skeleton_file: Path
    state_files: tuple[Path, ...]  # the models after actions 1..n
    #: every object's views: meta.json's, then those of turntable/<id>/ folders it does not list
    object_views: Mapping[str, tuple[View, ...]]

    @property
    def objects(self) -> tuple[str, ...]:
        """The ids of the objects with at least one view, in name order."""
        return tuple(sorted(oid for oid, vs in self.object_views.items() if vs))

    def views(self, object_id: str) -> tuple[View, ...]:
        """The views of ``object_id`` (empty for an unknown id)."""
        return tuple(self.object_views.get(object_id, ()))

    def load_views(self, object_id: str) -> list[np.ndarray]:
        """The view clouds of ``object_id`` (camera frame), in meta.json's order."""
        from perception.io import read_cloud

        return [read_cloud(self.path / v.file) for v in self.views(object_id)]

    def load_states(self) -> list[np.ndarray]:
        """The state models (turntable frame) after actions 1..n."""
        from perception.io import read_cloud

        return [read_cloud(p) for p in self.state_files]

    def load_skeleton(self) -> SkeletonStream:
        """The demonstrator's joint angles over time."""
        from perception.skeleton import read_skeleton

        return read_skeleton(self.skeleton_file)


def peek_meta(folder: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The raw meta.json object of ``folder``, None when absent or unreadable (to recognise a folder's writer)."""
    try:
        data = json.loads((Path(folder) / META).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def read_meta(folder: str | os.PathLike[str]) -> DemoMeta:
    """The validated meta.json of ``folder``."""
    path = Path(folder) / META
    data = load_json(path, "missing; not a demonstration folder")
    return DemoMeta.from_json(data, str(path))


def read_folder(folder: str | os.PathLike[str]) -> DemoFolder:
    """Validate a demonstration folder: meta.json, every listed view, the skeleton and the state models.

    What ``pad learn`` needs is what a folder must hold: views of at least two objects, a
    skeleton stream, and states 1..n (n >= 1) without gaps. A ``turntable/<id>/`` folder that
    meta.json does not list holds views of one full turn from angle 0, equally spaced, in name
    order (a rig that logs no angles).
    """
    root = Path(folder)
    if not root.is_dir():
        raise DemoFolderError(f"{root}: no such demonstration folder")
    meta = read_meta(root)
    where = str(root / META)
    tt = root / "turntable"
    if not tt.is_dir():
        raise DemoFolderError(f"{tt}: missing (one folder of scans per object shown)")
    views = dict(meta.views)
    for sub in sorted(p for p in tt.iterdir() if p.is_dir() and not p.name.startswith(".")):
        if sub.name not in views:
            views[sub.name] = _unlisted_views(sub)
        elif not views[sub.name]:
            raise DemoFolderError(f"{where}: views.{sub.name} must list the scans with their angle_rad")
    for oid, vs in meta.views.items():
        for v in vs:
            if not (root / v.file).is_file():
                raise DemoFolderError(f"{root / v.file}: missing (listed in meta.json views.{oid})")
    n_objects = sum(1 for vs in views.values() if vs)
    if n_objects < 2:
        raise DemoFolderError(f"{tt}: needs scans of at least two objects; found {n_objects}")
    return DemoFolder(root, meta, _skeleton_file(root, meta), _state_files(root, meta), views)


def _unlisted_views(sub: Path) -> tuple[View, ...]:
    """The clouds of a turntable/<id>/ folder meta.json does not list: one turn, equally spaced, name order."""
    files = sorted(p.name for p in sub.iterdir() if p.is_file() and p.suffix.lower() in (".ply", ".pcd"))
    if not files:
        raise DemoFolderError(f"{sub}: no views (.ply or .pcd), and meta.json lists none for '{sub.name}'")
    step = 2.0 * math.pi / len(files)
    return tuple(View(f"turntable/{sub.name}/{name}", k * step) for k, name in enumerate(files))


def _skeleton_file(root: Path, meta: DemoMeta) -> Path:
    if meta.skeleton is not None and (root / meta.skeleton.file).is_file():
        return root / meta.skeleton.file
    found = [root / n for n in SKELETON_FILES if (root / n).is_file()]
    if not found:
        raise DemoFolderError(f"{root}: missing skeleton.npz (or skeleton.csv)")
    return found[0]


def _state_files(root: Path, meta: DemoMeta) -> tuple[Path, ...]:
    sdir = root / "states"
    steps = {}
    if sdir.is_dir():
        for p in sdir.iterdir():
            m = _STEP_RE.match(p.name)
            if m:
                steps[int(m.group(1))] = p
    if not steps:
        raise DemoFolderError(f"{sdir}: no states/step_<i>.ply models of the assembled part")
    n = max(steps)
    gaps = [i for i in range(1, n + 1) if i not in steps]
    if gaps:
        raise DemoFolderError(f"{sdir}: step_{gaps[0]}.ply is missing (steps 1..{n} expected)")
    if meta.states and len(meta.states) != n:
        raise DemoFolderError(f"{root / META}: states lists {len(meta.states)} models; states/ holds {n}")
    return tuple(steps[i] for i in range(1, n + 1))


# ------------------------------------------------------------------------------ writing


def write_meta(folder: str | os.PathLike[str], meta: DemoMeta) -> Path:
    """Write ``meta.json`` (one space of indent, as every PAD folder has it)."""
    return write_atomic(Path(folder) / META, json.dumps(meta.to_json(), indent=1) + "\n")


def write_view(folder: str | os.PathLike[str], object_id: str, k: int, cloud: np.ndarray) -> str:
    """Write view ``k`` of ``object_id``; its path relative to the folder."""
    from perception.io import write_cloud

    rel = view_file(object_id, k)
    write_cloud(Path(folder) / rel, cloud)
    return rel


def write_state(folder: str | os.PathLike[str], step: int, cloud: np.ndarray) -> str:
    """Write the model after action ``step``; its path relative to the folder."""
    from perception.io import write_cloud

    rel = state_file(step)
    write_cloud(Path(folder) / rel, cloud)
    return rel


def write_skeleton_stream(folder: str | os.PathLike[str], stream: SkeletonStream) -> str:
    """Write the skeleton stream as ``skeleton.npz``; its file name."""
    from perception.skeleton import write_skeleton

    write_skeleton(Path(folder) / SKELETON_FILES[0], stream)
    return SKELETON_FILES[0]


@contextmanager
def building(target: str | os.PathLike[str], *, replace: bool = False) -> Iterator[Path]:
    """A hidden sibling of ``target`` to write a folder into, validated and renamed into place at the end.

    ``target`` must be absent or an empty folder, or (``replace``) a folder to replace as a whole;
    the caller checks which before the work starts. On any error the sibling is removed and
    ``target`` is left as it was.
    """
    dst = Path(target)
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dst.name}.", dir=dst.parent))
    try:
        yield tmp
        read_folder(tmp)  # the writer's own check: what it wrote is a folder pad learn reads
        _swap_into_place(tmp, dst, replace)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def _swap_into_place(tmp: Path, target: Path, replace: bool) -> None:
    if target.exists() and not replace:
        target.rmdir()  # empty (checked before): replaced by the finished folder in one rename
        os.replace(tmp, target)
        return
    if not target.exists():
        os.replace(tmp, target)
        return
    old = Path(tempfile.mkdtemp(prefix=f".{target.name}.old.", dir=target.parent))
    os.replace(target, old / "x")
    os.replace(tmp, target)
    shutil.rmtree(old, ignore_errors=True)
