"""pad.scene/1 files: round trip, the trial scene of `pad execute`, bad input in one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from domains.catalogue import load_catalogue
from domains.errors import InputError
from executor.scene_file import read_scene, trial_setup, write_scene

OBJECTS = ["baseboard", "bolt", "nut", "hammer"]


def test_a_scene_reads_back_as_written(tmp_path: Path) -> None:
    cat = load_catalogue()
    setup = trial_setup(cat, OBJECTS, seed=3)
    write_scene(tmp_path / "scene.json", setup)
    back = read_scene(tmp_path, cat)  # a folder holding scene.json
    assert list(back.placements) == OBJECTS and back.fixed == ("baseboard",)
    for oid in OBJECTS:
        np.testing.assert_allclose(back.placements[oid], setup.placements[oid], atol=1e-8)
    np.testing.assert_allclose(back.rests["hammer"], setup.rests["hammer"], atol=1e-8)


def test_trial_scenes_are_seeded() -> None:
    cat = load_catalogue()
    a, b = trial_setup(cat, OBJECTS, 0), trial_setup(cat, OBJECTS, 0)
    c = trial_setup(cat, OBJECTS, 0, trial=1)
    assert np.array_equal(a.placements["bolt"], b.placements["bolt"])
    assert not np.array_equal(a.placements["bolt"], c.placements["bolt"])


@pytest.mark.parametrize(
    "content, message",
    [
        ("{", "not valid JSON"),
        ('{"format": "pad.skill-script/1"}', "not a pad.scene/1 file"),
        ('{"format": "pad.scene/1", "objects": {}}', "must map object ids"),
        ('{"format": "pad.scene/1", "objects": {"lid": {"T_base_object": [[1]]}}}', "objects.lid is not in the catalogue"),
        ('{"format": "pad.scene/1", "objects": {"bolt": {"T_base_object": [[2,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,1]]}}}',
         "objects.bolt.T_base_object: must be a finite rigid"),
    ],
)
def test_bad_scenes_are_refused_in_one_line(tmp_path: Path, content: str, message: str) -> None:
    p = tmp_path / "s.json"
    p.write_text(content)
    with pytest.raises(InputError, match=message) as err:
        read_scene(p, load_catalogue())
    assert "\n" not in str(err.value)
    json.dumps(str(err.value))


def test_a_missing_scene_is_named(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such scene file"):
        read_scene(tmp_path)
