"""Kinesthetic-teaching folders: reading and writing DEMOS/<action>/*.csv|*.npz."""

from __future__ import annotations

import numpy as np
import pytest

from domains.errors import InputError
from learning.kinesthetic import read_demonstration, read_demonstrations, write_demonstrations


def _demo(n: int = 20) -> np.ndarray:
    t = np.linspace(0, 1, n)
    return np.column_stack([t, 0.1 * t, np.zeros(n), 0.2 - 0.1 * t, np.ones(n), np.zeros((n, 3))])


def test_round_trip_csv_and_npz(tmp_path) -> None:
    write_demonstrations(tmp_path, {"hammering": [_demo(), _demo(30)]})
    np.savez(tmp_path / "hammering" / "z.npz", demo=_demo(25))
    got = read_demonstrations(tmp_path)
    assert list(got) == ["hammering"] and [d.shape[0] for d in got["hammering"]] == [20, 30, 25]
    assert np.allclose(got["hammering"][0], _demo())


def test_csv_without_header_and_quaternions_normalised(tmp_path) -> None:
    d = _demo()
    d[:, 4] = 2.0
    p = tmp_path / "a.csv"
    p.write_text("\n".join(",".join(f"{v:.6f}" for v in row) for row in d))
    got = read_demonstration(p)
    assert np.allclose(got[:, 4], 1.0)


@pytest.mark.parametrize(
    "text, match",
    [
        ("t,x,y\n0,0,0\n", "header must be"),
        ("0,0,0,0,1,0,0,0\n0,0,0,0,1,0,0,0\n", "strictly increasing"),
        ("0,0,0,0,1,0,0,0\n", "at least 2"),
        ("0,0,0,0,1,0,0,a\n1,0,0,0,1,0,0,0\n", "not numeric"),
        ("", "at least 2"),
    ],
)
def test_rejects_bad_csv(tmp_path, text: str, match: str) -> None:
    p = tmp_path / "a.csv"
    p.write_text(text)
    with pytest.raises(InputError, match=match):
        read_demonstration(p)


def test_rejects_unknown_action_folder_and_empty_folders(tmp_path) -> None:
    (tmp_path / "dancing").mkdir()
    with pytest.raises(InputError, match="unknown action 'dancing'; known: aligning"):
        read_demonstrations(tmp_path)
    (tmp_path / "dancing").rmdir()
    (tmp_path / "sawing").mkdir()
    with pytest.raises(InputError, match="no .csv or .npz"):
        read_demonstrations(tmp_path)
    with pytest.raises(InputError, match="no such folder"):
        read_demonstrations(tmp_path / "nope")


def test_rejects_npz_with_several_unnamed_arrays(tmp_path) -> None:
    np.savez(tmp_path / "a.npz", a=_demo(), b=_demo())
    with pytest.raises(InputError, match="one array named 'demo'"):
        read_demonstration(tmp_path / "a.npz")
