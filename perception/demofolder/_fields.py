"""Checks of meta.json and truth.json fields: one error line naming the file, the field and the fault."""

from __future__ import annotations

import json
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np
from numpy.typing import NDArray

from domains.errors import DemoFolderError

FloatArray = NDArray[np.float64]


def load_json(path: Path, missing: str) -> Any:
    """The JSON in ``path``; DemoFolderError "PATH: <missing>" when absent, "PATH: not valid JSON" when unreadable."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise DemoFolderError(f"{path}: {missing}") from None
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as err:
        raise DemoFolderError(f"{path}: not valid JSON ({err})") from None


def put(out: dict[str, Any], key: str, value: Any) -> None:
    if value is not None:
        out[key] = value


def as_list(T: FloatArray | None) -> list[Any] | None:
    return None if T is None else T.tolist()


def json_object(data: Any, where: str, what: str) -> dict[str, Any]:
    if not isinstance(data, dict):
        raise DemoFolderError(f"{where}: {what} must be a JSON object")
    return data


def matrix(value: Any, where: str, what: str) -> FloatArray:
    try:
        T = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise DemoFolderError(f"{where}: {what} must be a 4x4 matrix of numbers") from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise DemoFolderError(f"{where}: {what} must be a finite 4x4 matrix")
    return T


def opt_matrix(value: Any, where: str, what: str) -> FloatArray | None:
    return None if value is None else matrix(value, where, what)


def number(value: Any, where: str, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise DemoFolderError(f"{where}: {what} must be a finite number; got {json.dumps(value)}")
    return value  # as written: an int stays an int when the folder is written again


def opt_number(value: Any, where: str, what: str) -> float | None:
    return None if value is None else number(value, where, what)


def opt_str(value: Any, where: str, what: str) -> str | None:
    if value is not None and not isinstance(value, str):
        raise DemoFolderError(f"{where}: {what} must be a string")
    return value


def relative(value: Any, where: str, what: str) -> str:
    """A path inside the folder, as written ('/'-separated, relative, no '..')."""
    if not isinstance(value, str) or not value:
        raise DemoFolderError(f"{where}: {what} must be a path relative to the folder")
    p = PurePosixPath(value)
    if p.is_absolute() or ".." in p.parts:
        raise DemoFolderError(f"{where}: {what} '{value}' must be a path inside the folder")
    return value
