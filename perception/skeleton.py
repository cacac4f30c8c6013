"""Skeleton streams: joint angles over time, read from and written to `skeleton.npz` / `.csv`.

A stream is what a skeleton tracker gives: sample times `t` (s), joint angles
(rad), one named channel per angle. Any number of channels and any rate are accepted; times must
increase strictly but need not be uniform (`resample` makes them so).
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from domains.errors import InputError
from domains.files import write_atomic

#: The paper's four right-arm angles (3.3.1), in this order.
PAPER_CHANNELS: tuple[str, ...] = (
    "right_elbow_roll",
    "right_elbow_yaw",
    "right_shoulder_roll",
    "right_shoulder_pitch",
)

#: The fewest samples a stream may have (one spotting window is 15).
MIN_SAMPLES = 2


class SkeletonError(InputError):
    """A skeleton stream is empty, too short, contains NaN, or its arrays disagree."""


@dataclass(frozen=True)
class SkeletonStream:
    """Joint angles over time: `t` (T,) s strictly increasing, `angles` (T,k) rad, `names` (k)."""

    t: np.ndarray
    angles: np.ndarray
    names: tuple[str, ...]

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        a = np.asarray(self.angles, dtype=float)
        if a.ndim == 1:
            a = a[:, None]
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "angles", a)
        object.__setattr__(self, "names", tuple(str(n) for n in self.names))
        validate(self)

    @property
    def rate_hz(self) -> float:
        """Mean sampling rate (Hz)."""
        return float((len(self.t) - 1) / (self.t[-1] - self.t[0]))

    def __len__(self) -> int:
        return int(self.t.shape[0])


def validate(stream: SkeletonStream, *, source: str = "skeleton stream") -> None:
    """Raise SkeletonError unless the stream is non-empty, finite and consistent."""
    t, a, names = stream.t, stream.angles, stream.names
    if t.ndim != 1:
        raise SkeletonError(f"{source}: t must be 1-D, got shape {t.shape}")
    if a.ndim != 2:
        raise SkeletonError(f"{source}: angles must be (T,k), got shape {a.shape}")
    if t.shape[0] == 0 or a.shape[0] == 0:
        raise SkeletonError(f"{source}: empty stream (no samples)")
    if a.shape[1] == 0:
        raise SkeletonError(f"{source}: no channels")
    if t.shape[0] != a.shape[0]:
        raise SkeletonError(
            f"{source}: mismatched lengths: t has {t.shape[0]} samples, angles {a.shape[0]}"
        )
    if len(names) != a.shape[1]:
        raise SkeletonError(f"{source}: {len(names)} names for {a.shape[1]} angle channels")
    if len(set(names)) != len(names):
        raise SkeletonError(f"{source}: duplicate channel names {list(names)}")
    if t.shape[0] < MIN_SAMPLES:
        raise SkeletonError(f"{source}: too short ({t.shape[0]} sample; need >= {MIN_SAMPLES})")
    if not np.all(np.isfinite(t)):
        raise SkeletonError(f"{source}: t contains NaN or infinite values")
    bad = ~np.isfinite(a)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise SkeletonError(
            f"{source}: NaN or infinite angle at sample {row} channel '{names[col]}' "
            f"({int(bad.sum())} bad values)"
        )
    if np.any(np.diff(t) <= 0):
        i = int(np.argmax(np.diff(t) <= 0))
        raise SkeletonError(f"{source}: t must increase strictly (t[{i + 1}] <= t[{i}])")


def read_skeleton(path: str | os.PathLike[str]) -> SkeletonStream:
    """Read `skeleton.npz` (t, angles, names) or `skeleton.csv` (header `t,name1,...`)."""
    p = Path(path)
    if p.is_dir():
        for name in ("skeleton.npz", "skeleton.csv"):
            if (p / name).is_file():
                return read_skeleton(p / name)
        raise SkeletonError(f"{p}: no skeleton.npz or skeleton.csv in this folder")
    if not p.is_file():
        raise SkeletonError(f"{p}: no such file")
    suffix = p.suffix.lower()
    if suffix == ".npz":
        return _read_npz(p)
    if suffix == ".csv":
        return _read_csv(p)
    raise SkeletonError(f"{p}: unknown skeleton format '{suffix}'; known: .npz, .csv")


def _read_npz(p: Path) -> SkeletonStream:
    try:
        with np.load(p, allow_pickle=False) as data:
            missing = [k for k in ("t", "angles") if k not in data.files]
            if missing:
                raise SkeletonError(f"{p}: missing arrays {missing}; has {sorted(data.files)}")
            t = np.asarray(data["t"], dtype=float)
            angles = np.asarray(data["angles"], dtype=float)
            if "names" in data.files:
                names = tuple(str(n) for n in np.atleast_1d(data["names"]))
            else:
                k = angles.shape[1] if angles.ndim == 2 else 1
                names = tuple(f"angle{i}" for i in range(k))
    except SkeletonError:
        raise
    except (OSError, ValueError, EOFError) as err:
        raise SkeletonError(f"{p}: not a readable .npz file ({err})") from None
    return _build(t, angles, names, str(p))


def _read_csv(p: Path) -> SkeletonStream:
    text = p.read_text(encoding="utf-8", errors="replace")
    lines = [ln for ln in text.splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise SkeletonError(f"{p}: empty stream (no header, no samples)")
    header = [h.strip() for h in lines[0].split(",")]
    if header[0].lower() != "t" or len(header) < 2:
        raise SkeletonError(f"{p}: header must be 't,name1,...', got '{lines[0][:60]}'")
    if len(lines) == 1:
        raise SkeletonError(f"{p}: empty stream (header only)")
    rows = []
    for i, ln in enumerate(lines[1:], start=2):
        cells = ln.split(",")
        if len(cells) != len(header):
            raise SkeletonError(f"{p}: line {i} has {len(cells)} values, header has {len(header)}")
        try:
            rows.append([float(c) for c in cells])
        except ValueError:
            raise SkeletonError(f"{p}: line {i}: not a number in '{ln[:60]}'") from None
    arr = np.asarray(rows, dtype=float)
    return _build(arr[:, 0], arr[:, 1:], tuple(header[1:]), str(p))


def _build(t: np.ndarray, angles: np.ndarray, names: tuple[str, ...], source: str) -> SkeletonStream:
    try:
        return SkeletonStream(t, angles, names)
    except SkeletonError as err:  # name the file in the message
        raise SkeletonError(f"{source}: {err.message.removeprefix('skeleton stream: ')}") from None


def write_skeleton(path: str | os.PathLike[str], stream: SkeletonStream) -> Path:
    """Write a stream atomically as `.npz` (t, angles, names) or `.csv` (by the suffix)."""
    p = Path(path)
    validate(stream)
    suffix = p.suffix.lower()
    if suffix == ".npz":
        buf = io.BytesIO()
        np.savez(buf, t=stream.t, angles=stream.angles, names=np.asarray(stream.names, dtype=str))
        return write_atomic(p, buf.getvalue())
    if suffix == ".csv":
        if any("," in n for n in stream.names):
            raise SkeletonError(f"channel names may not contain ',' in CSV: {list(stream.names)}")
        lines = [",".join(("t", *stream.names))]
        for ti, row in zip(stream.t, stream.angles, strict=True):
            lines.append(",".join([repr(float(ti))] + [repr(float(v)) for v in row]))
        return write_atomic(p, "\n".join(lines) + "\n")
    raise SkeletonError(f"{p}: unknown skeleton format '{suffix}'; known: .npz, .csv")


def resample(stream: SkeletonStream, rate_hz: float) -> SkeletonStream:
    """Linearly interpolate a stream onto a uniform grid at `rate_hz` from its first sample."""
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        raise SkeletonError(f"rate must be a positive number of Hz, got {rate_hz}")
    span = stream.t[-1] - stream.t[0]
    n = int(np.floor(span * rate_hz + 1e-9)) + 1
    if n < MIN_SAMPLES:
        raise SkeletonError(
            f"stream of {span:.3f} s is too short to resample at {rate_hz} Hz ({n} sample)"
        )
    t_new = stream.t[0] + np.arange(n) / rate_hz
    # Angles are unwrapped first so a jump across ±pi interpolates the short way.
    unwrapped = np.unwrap(stream.angles, axis=0)
    cols = [np.interp(t_new, stream.t, unwrapped[:, j]) for j in range(unwrapped.shape[1])]
    return SkeletonStream(t_new, np.stack(cols, axis=1), stream.names)
