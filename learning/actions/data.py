"""Labelled recordings for training and testing action models, from any source.

A source is a UEA/UCR `.ts` file (`tsfile`), a folder `DATA/<label>/*.npz|*.csv` of skeleton
recordings (one stream per file, the folder name its label), or anything that yields
(T,k) sequences with labels (the simulated demonstrator, `learning.trainer`). Every source
becomes a `LabelledSequences`, which is what training and testing take.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from domains.errors import InputError

#: Recording files of a DATA/<label>/ folder.
SUFFIXES = (".npz", ".csv")


@dataclass(frozen=True)
class LabelledSequences:
    """(T_i,k) sequences, their labels, the channel names and where they came from."""

    sequences: tuple[np.ndarray, ...]
    labels: tuple[str, ...]
    channels: tuple[str, ...]
    source: str

    def __post_init__(self) -> None:
        if len(self.sequences) != len(self.labels):
            raise InputError(f"{self.source}: {len(self.sequences)} sequences but {len(self.labels)} labels")
        if not self.sequences:
            raise InputError(f"{self.source}: no sequences")
        ks = {np.asarray(s).shape[1] if np.asarray(s).ndim == 2 else 1 for s in self.sequences}
        if len(ks) > 1:
            raise InputError(f"{self.source}: sequences have different numbers of channels: {sorted(ks)}")
        if len(self.channels) != ks.pop():
            raise InputError(f"{self.source}: {len(self.channels)} channel names for the sequences' channels")

    @classmethod
    def of(cls, sequences: Sequence[np.ndarray], labels: Sequence[str], source: str,
           channels: Sequence[str] | None = None) -> LabelledSequences:
        """Build from arrays; channels default to `ch0..`."""
        seqs = tuple(np.asarray(s, dtype=float).reshape(len(s), -1) for s in sequences)
        k = seqs[0].shape[1] if seqs else 0
        names = tuple(channels) if channels is not None else tuple(f"ch{i}" for i in range(k))
        return cls(seqs, tuple(str(x) for x in labels), names, source)

    @property
    def label_set(self) -> list[str]:
        """The distinct labels, sorted."""
        return sorted(set(self.labels))


def read_labelled(path: str | os.PathLike[str]) -> LabelledSequences:
    """A `.ts` file or a DATA/<label>/*.npz|*.csv folder; InputError (one line) on bad input."""
    p = Path(path)
    if p.is_file():
        if p.suffix.lower() != ".ts":
            raise InputError(f"{p}: not a .ts file or a DATA/<label>/*.npz|*.csv folder")
        return read_ts_file(p)
    if p.is_dir():
        return read_folder(p)
    raise InputError(f"{p}: no such file or folder")


def read_ts_file(path: Path) -> LabelledSequences:
    """The series and labels of a `.ts` file (channels named `dim0..`)."""
    from learning.actions.tsfile import read_ts

    ts = read_ts(path)
    names = tuple(f"dim{i}" for i in range(ts.n_channels))
    return LabelledSequences(ts.series, ts.labels, names, str(path))


def read_folder(data: Path) -> LabelledSequences:
    """DATA/<label>/*.npz|*.csv skeleton streams (every file with the same channel names)."""
    from perception.skeleton import read_skeleton

    seqs, labels = [], []
    names: tuple[str, ...] | None = None
    for sub in sorted(p for p in data.iterdir() if p.is_dir() and not p.name.startswith(".")):
        for f in sorted(p for p in sub.iterdir() if p.suffix.lower() in SUFFIXES):
            stream = read_skeleton(f)
            if names is None:
                names = stream.names
            elif stream.names != names:
                raise InputError(f"{f}: channels {list(stream.names)} differ from {list(names)}")
            seqs.append(stream.angles)
            labels.append(sub.name)
    if not seqs or names is None:
        raise InputError(f"{data}: no recordings found (expected DATA/<label>/*.npz|*.csv)")
    return LabelledSequences(tuple(seqs), tuple(labels), names, str(data))
