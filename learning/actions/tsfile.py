"""The UEA/UCR `.ts` time-series format: labelled uni- or multivariate series of any length.

A file is a header of `@key value` lines (`@problemName`, `@univariate`, `@dimensions`,
`@equalLength`, `@seriesLength`, `@classLabel true L1 L2 ...`, `@timeStamps`, `@missing`),
`#` comments, then `@data` and one series per line: the channels separated by `:`, the values
of a channel by `,`, the class label last. Channels of one series may be padded at the end
with `?` (missing); such trailing padding is dropped, a gap inside a series is refused.
Every error names the file and line: truncated data, a label the header does not declare, a
series whose channel count differs from the header's or the first series', time stamps.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from domains.errors import InputError


class TsFormatError(InputError):
    """A `.ts` file is malformed: rendered as `file:line: message`."""

    def __init__(self, path: str | os.PathLike[str], line: int, message: str) -> None:
        self.path = str(path)
        self.line = line
        super().__init__(f"{path}:{line}: {message}")


@dataclass(frozen=True)
class TsData:
    """The series of one `.ts` file: (T_i, k) arrays, their labels, the declared label order."""

    path: str
    problem: str
    series: tuple[np.ndarray, ...]
    labels: tuple[str, ...]
    class_labels: tuple[str, ...]

    @property
    def n_channels(self) -> int:
        """Channels per series (every series has the same)."""
        return int(self.series[0].shape[1])


def _bool(path: Path, line: int, key: str, value: str) -> bool:
    v = value.strip().lower()
    if v not in ("true", "false"):
        raise TsFormatError(path, line, f"@{key} must be true or false, got {value.strip()!r}")
    return v == "true"


def _channel(path: Path, line: int, dim: int, text: str) -> np.ndarray:
    """One channel's comma-separated values; trailing `?` padding dropped."""
    parts = [p.strip() for p in text.split(",")]
    while parts and parts[-1] in ("?", "NaN", "nan", ""):
        parts.pop()
    if not parts:
        raise TsFormatError(path, line, f"channel {dim + 1} has no values")
    values = []
    for p in parts:
        try:
            v = float(p)
        except ValueError:
            if p in ("?", "NaN", "nan"):
                raise TsFormatError(path, line, f"channel {dim + 1}: a missing value inside the series") from None
            raise TsFormatError(path, line, f"channel {dim + 1}: {p[:30]!r} is not a number") from None
        if not math.isfinite(v):
            raise TsFormatError(path, line, f"channel {dim + 1}: {p!r} is not finite")
        values.append(v)
    return np.asarray(values, dtype=float)


def _read_text(p: Path) -> str:
    try:
        return p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{p}: is a folder, expected a .ts file") from None
    except UnicodeDecodeError as err:
        raise InputError(f"{p}: not a UTF-8 text file ({err.reason})") from None


@dataclass
class _Header:
    """The `@key value` lines read so far; `dims` and `class_labels` are fixed at `@data`."""

    fields: dict[str, str]
    class_labels: tuple[str, ...] | None = None
    dims: int | None = None


def _header_line(p: Path, n: int, line: str, head: _Header) -> bool:
    """Read one header line into `head`; True when it is the `@data` line."""
    if not line.startswith("@"):
        raise TsFormatError(p, n, "data before the @data line")
    key, _, value = line[1:].partition(" ")
    key = key.lower()
    if key == "data":
        if head.class_labels is None:
            raise TsFormatError(p, n, "no '@classLabel true ...' line before @data (labels are needed)")
        if _bool(p, n, "timestamps", head.fields.get("timestamps", "false")):
            raise TsFormatError(p, n, "@timeStamps true is not supported (give evenly sampled series)")
        if "dimensions" in head.fields:
            head.dims = _positive(p, n, "dimensions", head.fields["dimensions"])
        elif _bool(p, n, "univariate", head.fields.get("univariate", "false")):
            head.dims = 1
        return True
    if key == "classlabel":
        words = value.split()
        if not words or not _bool(p, n, "classLabel", words[0]):
            raise TsFormatError(p, n, "@classLabel must be 'true' followed by the labels")
        if len(words) < 3:
            raise TsFormatError(p, n, "@classLabel declares fewer than two labels")
        head.class_labels = tuple(words[1:])
    head.fields[key] = value
    return False


def _series_line(p: Path, n: int, line: str, head: _Header) -> tuple[np.ndarray, str]:
    """One data line: its (T,k) series and label (the first series fixes `dims` if undeclared)."""
    fields = line.split(":")
    label = fields[-1].strip()
    if len(fields) < 2:
        raise TsFormatError(p, n, "truncated series: no ':' before a class label")
    assert head.class_labels is not None
    if label not in head.class_labels:
        # "1,2:3,4" cut after a channel leaves values where the label should be.
        hint = " (truncated line?)" if "," in label else ""
        raise TsFormatError(p, n, f"label {label[:30]!r} is not one of @classLabel's "
                                  f"{' '.join(head.class_labels)}{hint}")
    chans = fields[:-1]
    if head.dims is None:
        head.dims = len(chans)
    if len(chans) != head.dims:
        raise TsFormatError(p, n, f"series has {len(chans)} channels; expected {head.dims} (mixed dimensions)")
    cols = [_channel(p, n, d, c) for d, c in enumerate(chans)]
    lengths = {c.shape[0] for c in cols}
    if len(lengths) > 1:
        raise TsFormatError(p, n, f"channels of one series differ in length: {sorted(lengths)}")
    return np.stack(cols, axis=1), label


def read_ts(path: str | os.PathLike[str]) -> TsData:
    """Read a `.ts` file with class labels; every failure is a TsFormatError naming the line."""
    p = Path(path)
    text = _read_text(p)
    head = _Header({})
    series: list[np.ndarray] = []
    labels: list[str] = []
    rows: list[int] = []  # the line of each series
    in_data = False
    last = 0
    for n, raw in enumerate(text.splitlines(), start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        last = n
        if not in_data:
            in_data = _header_line(p, n, line, head)
            continue
        s, label = _series_line(p, n, line, head)
        series.append(s)
        labels.append(label)
        rows.append(n)
    if not in_data:
        raise TsFormatError(p, max(last, 1), "no @data line (truncated header?)")
    if not series:
        raise TsFormatError(p, max(last, 1), "no series after @data")
    if "serieslength" in head.fields and _bool(p, last, "equalLength", head.fields.get("equallength", "false")):
        want = _positive(p, last, "seriesLength", head.fields["serieslength"])
        for s, row in zip(series, rows, strict=True):
            if s.shape[0] != want:
                raise TsFormatError(p, row, f"series has {s.shape[0]} values; @seriesLength is {want}")
    assert head.class_labels is not None
    return TsData(str(p), head.fields.get("problemname", p.stem).strip(), tuple(series), tuple(labels),
                  head.class_labels)


def _positive(path: Path, line: int, key: str, value: str) -> int:
    try:
        v = int(value.strip())
    except ValueError:
        raise TsFormatError(path, line, f"@{key} must be a positive integer, got {value.strip()!r}") from None
    if v < 1:
        raise TsFormatError(path, line, f"@{key} must be a positive integer, got {v}")
    return v
