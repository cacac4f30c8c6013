"""Workcell scenes as data: the seeded scene of an execution trial, and ``pad.scene/1`` files.

A scene is where each object stands in the robot's base frame before anything moves (an
``executor.sim.scene.Setup``). ``pad execute`` builds trial k of seed s with
``trial_setup(catalogue, objects, s, k)``; ``pad learn`` and ``pad check --scene`` compute the
reach facts of a problem on such a scene (executor.reach).

``pad.scene/1`` (JSON)::

    {"format": "pad.scene/1",
     "objects": {"<id>": {"T_base_object": [[4x4]], "fixed": true|false,
                          "rest": [[4x4]]}, ...}}

``T_base_object``: the object's model frame in the robot base frame (m); ``fixed``: the object
never moves (the baseboard, by default); ``rest``: where the operator puts a tool back
(default: where it stands).
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from domains.catalogue import Catalogue
from domains.errors import InputError
from domains.files import write_atomic
from domains.se3 import is_rigid
from executor.sim.scene import Setup, random_setup

SCENE_FORMAT = "pad.scene/1"
#: Name of the scene file inside a folder (pad learn's output, a demonstration folder).
SCENE_FILE = "scene.json"


def trial_setup(catalogue: Catalogue, objects: Iterable[str], seed: int, trial: int = 0) -> Setup:
    """The scene of ``pad execute``'s trial ``trial`` (0-based) with ``--seed seed``."""
    return random_setup(catalogue, list(objects), np.random.default_rng([seed, trial]))


def scene_json(setup: Setup) -> dict[str, Any]:
    """The ``pad.scene/1`` object of a scene."""
    objects: dict[str, Any] = {}
    for oid, T in setup.placements.items():
        entry: dict[str, Any] = {"T_base_object": _rows(T), "fixed": oid in setup.fixed}
        if oid in setup.rests and not np.allclose(setup.rests[oid], T):
            entry["rest"] = _rows(setup.rests[oid])
        objects[oid] = entry
    return {"format": SCENE_FORMAT, "objects": objects}


def write_scene(path: str | Path, setup: Setup) -> Path:
    """Write a scene as ``pad.scene/1`` (atomically)."""
    write_atomic(Path(path), json.dumps(scene_json(setup), indent=1) + "\n")
    return Path(path)


def scene_path(path: str | Path) -> Path:
    """The scene file a ``--scene`` argument names: the file itself, or a folder's scene.json."""
    p = Path(path)
    if p.is_dir():
        p = p / SCENE_FILE
    if not p.is_file():
        raise InputError(f"{p}: no such scene file (pad.scene/1 JSON, or a folder holding {SCENE_FILE})")
    return p


def read_scene(path: str | Path, catalogue: Catalogue | None = None) -> Setup:
    """Read a ``pad.scene/1`` file (or a folder's scene.json); InputError naming what is wrong."""
    p = scene_path(path)
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise InputError(f"{p}: not valid JSON ({err})") from None
    if not isinstance(data, dict) or data.get("format") != SCENE_FORMAT:
        raise InputError(f"{p}: not a {SCENE_FORMAT} file (\"format\": \"{SCENE_FORMAT}\" expected)")
    objects = data.get("objects")
    if not isinstance(objects, dict) or not objects:
        raise InputError(f"{p}: \"objects\" must map object ids to their poses")
    placements: dict[str, np.ndarray] = {}
    rests: dict[str, np.ndarray] = {}
    fixed: list[str] = []
    for oid, entry in objects.items():
        if catalogue is not None and oid not in catalogue:
            raise InputError(f"{p}: objects.{oid} is not in the catalogue; known: {', '.join(catalogue.ids())}")
        if not isinstance(entry, dict):
            raise InputError(f"{p}: objects.{oid} must be an object with T_base_object")
        placements[oid] = _pose(entry.get("T_base_object"), f"{p}: objects.{oid}.T_base_object")
        if "rest" in entry:
            rests[oid] = _pose(entry["rest"], f"{p}: objects.{oid}.rest")
        elif catalogue is not None and catalogue.get(oid).kind == "tool":
            rests[oid] = placements[oid]
        fixed_flag = entry.get("fixed", oid == "baseboard")
        if not isinstance(fixed_flag, bool):
            raise InputError(f"{p}: objects.{oid}.fixed must be true or false")
        if fixed_flag:
            fixed.append(oid)
    return Setup(placements=placements, fixed=tuple(fixed), rests=rests)


def _rows(T: np.ndarray) -> list[list[float]]:
    return [[round(float(v), 9) for v in row] for row in np.asarray(T, dtype=float)]


def _pose(value: Any, where: str) -> np.ndarray:
    try:
        T = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{where}: must be a 4x4 matrix of numbers") from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)) or not is_rigid(T, tol=1e-6):
        raise InputError(f"{where}: must be a finite rigid 4x4 transform (rotation, translation in m)")
    return T
