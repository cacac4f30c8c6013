"""Evidence providers: recogniser outcomes cached per (object, scan seed), confusion measured."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from domains.errors import InputError
from learning.evidence import RecognizerEvidence


@dataclass(frozen=True)
class _Det:
    name: str


class _FakeRecognizer:
    """Says what the scan's first value encodes; counts its calls."""

    def __init__(self, names: list[str]) -> None:
        self.names = names
        self.calls = 0

    def find(self, scene: np.ndarray) -> list[_Det]:
        self.calls += 1
        k = int(scene[0])
        return [] if k < 0 else [_Det(self.names[k])]


def _scan(object_id: str, seed: int) -> np.ndarray:
    names = ["bolt", "nut", "hammer", "saw"]
    if object_id == "nut" and seed % 2:  # every other nut scan is taken for a bolt
        return np.array([0.0])
    if object_id == "saw" and seed == 1:
        return np.array([-1.0])  # the saw is missed
    return np.array([float(names.index(object_id))])


def test_caches_outcomes_and_measures_confusion(tmp_path: Path) -> None:
    rec = _FakeRecognizer(["bolt", "nut", "hammer", "saw"])
    cache = tmp_path / "c.json"
    ev = RecognizerEvidence(rec, _scan, parts=["bolt", "nut"], tools=["hammer", "saw"],
                            calibration_seeds=[0, 1, 2, 3], cache_file=cache)
    assert ev.decide("nut", "part", 1) == "bolt"
    assert ev.decide("nut", "part", 1) == "bolt" and rec.calls == 1
    assert ev.decide(None, "tool", 0) is None
    conf = ev.confusion("part")
    assert conf.accuracy()["nut"] == pytest.approx(0.5) and conf.accuracy()["bolt"] == 1.0
    tconf = ev.confusion("tool")
    assert tconf.matrix[tconf.labels.index("saw"), tconf.labels.index("none")] == 1
    # A second provider reads the cache and never runs its recogniser.
    rec2 = _FakeRecognizer(["bolt", "nut", "hammer", "saw"])
    ev2 = RecognizerEvidence(rec2, _scan, parts=["bolt", "nut"], tools=["hammer", "saw"],
                             calibration_seeds=[0, 1, 2, 3], cache_file=cache)
    assert ev2.decide("nut", "part", 1) == "bolt" and rec2.calls == 0
    assert "part/nut/1" in json.loads(cache.read_text())


def test_factory_is_built_only_on_a_cache_miss(tmp_path: Path) -> None:
    built: list[str] = []

    def factory(kind: str) -> _FakeRecognizer:
        built.append(kind)
        return _FakeRecognizer(["bolt", "nut", "hammer", "saw"])

    ev = RecognizerEvidence(factory, _scan, parts=["bolt", "nut"], tools=["hammer", "saw"])
    assert ev.decide("hammer", "tool", 0) == "hammer" and built == ["tool"]
    with pytest.raises(InputError, match="unknown part 'plate'"):
        ev.decide("plate", "part", 0)


@pytest.mark.slow
def test_real_recogniser_names_a_bolt_on_the_rig() -> None:
    from learning.evidence import rig_provider

    ev = rig_provider(["bolt", "nut", "screw", "baseboard"], ["hammer"], calibration_seeds=[0])
    # The plain rig's scans of these two are recognised (every cached seed of Table 3's runs);
    # a recogniser that confuses them, or finds nothing, fails here.
    assert ev.decide("bolt", "part", 0) == "bolt"
    assert ev.decide("baseboard", "part", 0) == "baseboard"


def test_an_object_scanned_but_not_recognised_is_unknown_not_none(tmp_path: Path) -> None:
    from learning.actions.bayes import UNKNOWN

    def scan(object_id: str, seed: int) -> np.ndarray:
        cloud = np.zeros(200)  # a real-sized cloud: an object is there
        cloud[0] = -1.0 if (object_id == "saw" and seed % 2) else ["hammer", "saw"].index(object_id) + 2
        return cloud

    cache = tmp_path / "c.json"
    rec = _FakeRecognizer(["bolt", "nut", "hammer", "saw"])
    ev = RecognizerEvidence(rec, scan, parts=["bolt", "nut"], tools=["hammer", "saw"],
                            calibration_seeds=[0, 1, 2, 3], cache_file=cache)
    assert ev.decide("saw", "tool", 1) == UNKNOWN and ev.decide("saw", "tool", 0) == "saw"
    assert ev.decide(None, "tool", 1) is None  # nothing scanned: no tool
    conf = ev.confusion("tool")
    saw, unk, none = (conf.labels.index(k) for k in ("saw", UNKNOWN, "none"))
    assert conf.matrix[saw, unk] == 2 and conf.matrix[saw, none] == 0 and conf.matrix[none, none] == 4
    # An outcome cached without its point count (older caches) is scanned again, never re-recognised.
    data = json.loads(cache.read_text())
    assert data["points/tool/saw/1"] == 200
    del data["points/tool/saw/1"]
    cache.write_text(json.dumps(data))
    rec2 = _FakeRecognizer(["bolt", "nut", "hammer", "saw"])
    ev2 = RecognizerEvidence(rec2, scan, parts=["bolt", "nut"], tools=["hammer", "saw"], cache_file=cache)
    assert ev2.decide("saw", "tool", 1) == UNKNOWN and rec2.calls == 0
