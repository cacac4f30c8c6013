"""Skeleton stream I/O: formats, resampling, and clear errors on bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from perception.skeleton import (
    SkeletonError,
    SkeletonStream,
    read_skeleton,
    resample,
    write_skeleton,
)


def _stream(n: int = 30, k: int = 3) -> SkeletonStream:
    t = np.linspace(0.0, 1.5, n)
    angles = np.stack([np.sin(t * (j + 1)) for j in range(k)], axis=1)
    return SkeletonStream(t, angles, tuple(f"joint{j}" for j in range(k)))


@pytest.mark.parametrize("suffix", [".npz", ".csv"])
def test_round_trips_any_channel_count(tmp_path: Path, suffix: str) -> None:
    s = _stream(k=5)
    path = write_skeleton(tmp_path / f"skeleton{suffix}", s)
    back = read_skeleton(path)
    assert back.names == s.names
    np.testing.assert_allclose(back.t, s.t)
    np.testing.assert_allclose(back.angles, s.angles)


def test_reads_folder_with_skeleton_npz(tmp_path: Path) -> None:
    write_skeleton(tmp_path / "skeleton.npz", _stream())
    assert len(read_skeleton(tmp_path)) == 30


def test_reads_csv_written_by_hand_with_non_uniform_times(tmp_path: Path) -> None:
    (tmp_path / "s.csv").write_text("t,a,b\n0.0,0.1,0.2\n0.04,0.2,0.3\n0.11,0.3,0.1\n")
    s = read_skeleton(tmp_path / "s.csv")
    assert s.names == ("a", "b") and s.angles.shape == (3, 2)
    r = resample(s, 50.0)
    np.testing.assert_allclose(np.diff(r.t), 0.02)
    np.testing.assert_allclose(r.angles[1], [0.15, 0.25])  # halfway between the first two


def test_rejects_empty_stream(tmp_path: Path) -> None:
    (tmp_path / "s.csv").write_text("t,a\n")
    with pytest.raises(SkeletonError, match="empty"):
        read_skeleton(tmp_path / "s.csv")
    with pytest.raises(SkeletonError, match="empty"):
        SkeletonStream(np.zeros(0), np.zeros((0, 2)), ("a", "b"))


def test_rejects_too_short_stream() -> None:
    with pytest.raises(SkeletonError, match="too short"):
        SkeletonStream(np.zeros(1), np.zeros((1, 2)), ("a", "b"))


def test_rejects_nan_naming_sample_and_channel(tmp_path: Path) -> None:
    angles = np.zeros((5, 2))
    angles[3, 1] = np.nan
    np.savez(tmp_path / "bad.npz", t=np.arange(5.0), angles=angles, names=np.array(["a", "b"]))
    with pytest.raises(SkeletonError, match=r"bad.npz.*sample 3 channel 'b'"):
        read_skeleton(tmp_path / "bad.npz")


def test_rejects_mismatched_lengths(tmp_path: Path) -> None:
    np.savez(tmp_path / "bad.npz", t=np.arange(5.0), angles=np.zeros((4, 2)), names=np.array(["a", "b"]))
    with pytest.raises(SkeletonError, match="mismatched lengths"):
        read_skeleton(tmp_path / "bad.npz")
    with pytest.raises(SkeletonError, match="2 names for 3"):
        SkeletonStream(np.arange(4.0), np.zeros((4, 3)), ("a", "b"))


def test_rejects_times_that_do_not_increase() -> None:
    with pytest.raises(SkeletonError, match="increase"):
        SkeletonStream(np.array([0.0, 0.1, 0.1]), np.zeros((3, 1)), ("a",))


def test_rejects_unknown_format_and_ragged_csv(tmp_path: Path) -> None:
    with pytest.raises(SkeletonError, match="known: .npz, .csv"):
        write_skeleton(tmp_path / "s.txt", _stream())
    (tmp_path / "r.csv").write_text("t,a\n0,1\n0.1\n")
    with pytest.raises(SkeletonError, match="line 3"):
        read_skeleton(tmp_path / "r.csv")


def test_refuses_pickled_npz(tmp_path: Path) -> None:
    np.savez(tmp_path / "p.npz", t=np.arange(3.0), angles=np.array([{"x": 1}] * 3, dtype=object))
    with pytest.raises(SkeletonError):
        read_skeleton(tmp_path / "p.npz")
