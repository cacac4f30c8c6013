"""Kinesthetic-teaching folders: ``DEMOS/<action>/*.csv | *.npz``, one demonstration per file.

A CSV has the 8 columns ``t,x,y,z,qw,qx,qy,qz`` (s, m; gripper in the part frame), an optional
header line naming them, comma separated. An ``.npz`` holds one (T, 8) array named ``demo`` (or
its only array). Folder names must be action names.
"""

from __future__ import annotations

import io
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from domains.errors import InputError
from domains.files import write_atomic
from domains.vocabulary import ACTIONS
from learning.primitives import validate_demos

FloatArray = NDArray[np.float64]

COLUMNS = ("t", "x", "y", "z", "qw", "qx", "qy", "qz")


def _read_csv(path: Path) -> FloatArray:
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(f"{path}: cannot read ({err})") from None
    rows = [ln for ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
    if rows and not _is_numeric(rows[0].split(",")[0]):
        header = [c.strip().lower() for c in rows[0].split(",")]
        if tuple(header) != COLUMNS:
            raise InputError(f"{path}: header must be {','.join(COLUMNS)}; got {rows[0].strip()}")
        rows = rows[1:]
    data = []
    for i, ln in enumerate(rows, start=1):
        cells = ln.split(",")
        if len(cells) != 8:
            raise InputError(f"{path}: row {i} has {len(cells)} values; need 8 ({','.join(COLUMNS)})")
        try:
            data.append([float(c) for c in cells])
        except ValueError:
            raise InputError(f"{path}: row {i} is not numeric: {ln.strip()}") from None
    return np.asarray(data, dtype=float).reshape(-1, 8)


def _is_numeric(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _read_npz(path: Path) -> FloatArray:
    try:
        with np.load(path, allow_pickle=False) as z:
            names = list(z.files)
            if "demo" in names:
                return np.asarray(z["demo"], dtype=float)
            if len(names) == 1:
                return np.asarray(z[names[0]], dtype=float)
    except (OSError, ValueError) as err:
        raise InputError(f"{path}: not a readable .npz ({err})") from None
    raise InputError(f"{path}: holds {names}; expected one array named 'demo'")


def read_demonstration(path: str | os.PathLike[str]) -> FloatArray:
    """One (T, 8) demonstration from a .csv or .npz file, checked."""
    p = Path(path)
    if p.suffix.lower() == ".csv":
        arr = _read_csv(p)
    elif p.suffix.lower() == ".npz":
        arr = _read_npz(p)
    else:
        raise InputError(f"{p}: unknown demonstration format '{p.suffix}'; known: .csv, .npz")
    try:
        return validate_demos([arr])[0]
    except InputError as err:
        raise InputError(f"{p}: {str(err).replace('demonstration 0', 'demonstration')}") from None


def read_demonstrations(folder: str | os.PathLike[str]) -> dict[str, list[FloatArray]]:
    """Every action's demonstrations of a ``DEMOS/<action>/*`` folder, files in name order."""
    root = Path(folder)
    if not root.is_dir():
        raise InputError(f"{root}: no such folder of demonstrations")
    out: dict[str, list[FloatArray]] = {}
    for sub in sorted(p for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")):
        if sub.name not in ACTIONS:
            raise InputError(f"{sub}: unknown action '{sub.name}'; known: {', '.join(sorted(ACTIONS))}")
        files = sorted(p for p in sub.iterdir() if p.suffix.lower() in (".csv", ".npz"))
        if not files:
            raise InputError(f"{sub}: no .csv or .npz demonstrations")
        out[sub.name] = [read_demonstration(f) for f in files]
    if not out:
        raise InputError(f"{root}: no <action>/ folders (expected e.g. {root}/hammering/demo_0.csv)")
    return out


def write_demonstrations(folder: str | os.PathLike[str], demos: Mapping[str, Sequence[FloatArray]]) -> list[Path]:
    """Write ``folder/<action>/demo_<i>.csv`` with a header; returns the paths written."""
    root = Path(folder)
    paths = []
    for action, items in demos.items():
        for i, d in enumerate(items):
            buf = io.StringIO()
            np.savetxt(buf, np.asarray(d, dtype=float), delimiter=",", header=",".join(COLUMNS), comments="",
                       fmt="%.9g")
            paths.append(write_atomic(root / action / f"demo_{i}.csv", buf.getvalue()))
    return paths
