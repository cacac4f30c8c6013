"""The UEA/UCR .ts reader: formats it accepts, and one clear located error for what it refuses."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from domains.errors import InputError
from learning.actions.data import read_labelled
from learning.actions.tsfile import TsFormatError, read_ts

UNI = """# a comment
@problemName Toy
@timeStamps false
@univariate true
@equalLength true
@seriesLength 4
@classLabel true up down
@data
1,2,3,4:up
4,3,2,1:down
"""

MULTI = """@problemName Toy2
@timeStamps false
@univariate false
@dimensions 2
@equalLength false
@classLabel true a b c
@data
1,2,3:4,5,6:a
1,2:3,4:b
1,2,3,4,?:5,6,7,8,?:c
"""


def _write(tmp_path: Path, text: str, name: str = "x.ts") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_reads_univariate_equal_length(tmp_path: Path) -> None:
    ts = read_ts(_write(tmp_path, UNI))
    assert ts.problem == "Toy" and ts.class_labels == ("up", "down") and ts.labels == ("up", "down")
    assert ts.n_channels == 1 and [s.shape for s in ts.series] == [(4, 1), (4, 1)]
    np.testing.assert_array_equal(ts.series[1][:, 0], [4, 3, 2, 1])


def test_reads_multivariate_unequal_length_dropping_trailing_padding(tmp_path: Path) -> None:
    data = read_labelled(_write(tmp_path, MULTI))
    assert [s.shape for s in data.sequences] == [(3, 2), (2, 2), (4, 2)]
    assert data.labels == ("a", "b", "c") and data.channels == ("dim0", "dim1")
    np.testing.assert_array_equal(data.sequences[0][:, 1], [4, 5, 6])


@pytest.mark.parametrize(("text", "line", "message"), [
    (UNI.replace("4,3,2,1:down", "4,3,2,1:sideways"), 10, "label 'sideways' is not one of"),
    (UNI.replace("4,3,2,1:down", "4,3,2"), 10, "truncated series"),
    (MULTI.replace("1,2:3,4:b", "1,2:3,4"), 9, "truncated line"),
    (MULTI.replace("1,2:3,4:b", "1,2:b"), 9, "mixed dimensions"),
    (MULTI.replace("1,2:3,4:b", "1,2,3,4:5:6:b"), 9, "mixed dimensions"),
    (UNI.split("@data")[0], 7, "no @data line"),
    (UNI.replace("1,2,3,4:up", "1,2,?,4:up"), 9, "missing value inside"),
    (UNI.replace("1,2,3,4:up", "1,2,x,4:up"), 9, "'x' is not a number"),
    (UNI.replace("1,2,3,4:up", "1,2,3:up"), 9, "@seriesLength is 4"),
    (UNI.replace("@classLabel true up down", "@classLabel false"), 7, "@classLabel must be 'true'"),
    (UNI.replace("@timeStamps false", "@timeStamps true"), 8, "@timeStamps true is not supported"),
])
def test_bad_files_name_file_and_line(tmp_path: Path, text: str, line: int, message: str) -> None:
    p = _write(tmp_path, text)
    with pytest.raises(TsFormatError, match=message) as err:
        read_ts(p)
    assert str(err.value).startswith(f"{p}:{line}: ") and "\n" not in str(err.value)


def test_not_a_ts_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such file or folder"):
        read_labelled(tmp_path / "missing.ts")
    with pytest.raises(InputError, match="not a .ts file"):
        read_labelled(_write(tmp_path, "x", "x.txt"))
    (tmp_path / "bin.ts").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(InputError, match="not a UTF-8"):
        read_labelled(tmp_path / "bin.ts")


def test_reads_the_shared_real_sets(reference_dir: Path) -> None:
    folder = reference_dir / "motion" / "JapaneseVowels"
    train = read_labelled(folder / "JapaneseVowels_TRAIN.ts")
    assert len(train.sequences) == 270 and train.sequences[0].shape[1] == 12
    assert len(train.label_set) == 9 and {s.shape[0] for s in train.sequences} >= {7, 26}
