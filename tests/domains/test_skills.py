"""Skill scripts: JSON round trip, schema validation and every kind of bad file."""

from __future__ import annotations

import copy
import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from domains.errors import SkillScriptError
from domains.skills import SCHEMA_PATH, Skill, SkillScript, read_skill_script, write_skill_script
from domains.state import AssemblyState
from domains.vocabulary import ACTIONS

PAPER = Path(__file__).resolve().parents[2] / "domains" / "assembly" / "scenarios" / "paper.json"


@pytest.fixture
def paper() -> dict[str, Any]:
    return json.loads(PAPER.read_text())


def _err(data: Any) -> str:
    with pytest.raises(SkillScriptError) as e:
        SkillScript.from_json(data, source="s.json")
    return str(e.value)


def test_paper_script_is_table4_with_its_ground_truth() -> None:
    s = read_skill_script(PAPER)
    assert [(k.action, k.tool, k.part, k.reference, k.result) for k in s.steps] == [
        ("inserting", None, "bolt", "baseboard", "cp1"),
        ("hammering", "hammer", "bolt", "baseboard", "cp2"),
        ("wrenching", "wrench", "bolt", "baseboard", "cp3"),
        ("aligning", None, "nut", "cp3", "cp4"),
        ("inserting", None, "screw", "cp4", "cp5"),
        ("screwing", "screwdriver", "screw", "cp4", "cp6"),
    ]
    truth = [((43, 0, 0), 0), ((43, 0, -34), 0), ((43, 0, -34), 30), ((-45, 0, 0), 0), ((-45, 0, 0), 0), ((-45, 0, -51), 0)]
    for k, (t, phi) in zip(s.steps, truth, strict=True):
        assert k.state.isclose(AssemblyState.from_mm_deg(t, (0, 0, phi)), tol_mm=1e-9, tol_deg=1e-9)
    assert s.base_of("cp4") == "baseboard" and s.base_of("nut") == "nut"
    assert s.step_for("screwing", "screw").result == "cp6"


def test_json_round_trip_is_exact_and_keeps_unknown_keys(tmp_path: Path, paper: dict[str, Any]) -> None:
    paper["x-recorded-by"] = "rig 2"
    paper["steps"][1]["x-frames"] = [10, 42]
    paper["steps"][1]["state"]["x-rms-mm"] = 1.662
    paper["steps"][1]["confidence"]["x-hmm"] = 0.8
    s = SkillScript.from_json(paper)
    out = tmp_path / "out.json"
    write_skill_script(out, s)
    back = json.loads(out.read_text())
    assert back == paper
    s2 = read_skill_script(out)
    assert s2.extra == {"x-recorded-by": "rig 2"} and s2.steps[1].extra == {"x-frames": [10, 42]}
    assert np.array_equal(s2.steps[2].state.matrix, s.steps[2].state.matrix)
    assert s2.dumps() == s.dumps()


def test_script_built_in_code_serialises_to_the_contract_shape() -> None:
    s = SkillScript(
        [Skill("inserting", None, "bolt", "baseboard", "cp1", AssemblyState.from_mm_deg((43, 0, 0)),
               {"action": 0.97, "part": 0.99, "tool": None})],
        {"bolt": "part", "baseboard": "part"},
    )
    j = s.to_json()
    assert j["format"] == "pad.skill-script/1"
    assert set(j["steps"][0]) == {"action", "tool", "part", "reference", "result", "state", "confidence"}
    assert j["steps"][0]["state"]["translation_mm"] == [43.0, 0.0, 0.0]
    assert SkillScript.from_json(s.dumps()).steps[0].confidence == {"action": 0.97, "part": 0.99, "tool": None}


def test_schema_enum_matches_the_vocabulary() -> None:
    schema = json.loads(SCHEMA_PATH.read_text())
    assert tuple(schema["$defs"]["step"]["properties"]["action"]["enum"]) == ACTIONS


def _mutate(paper: dict[str, Any], fn) -> dict[str, Any]:
    d = copy.deepcopy(paper)
    fn(d)
    return d


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.update(format="pad.skill-script/2"), r"format: expected 'pad.skill-script/1'"),
        (lambda d: d.pop("steps"), r"'steps' is a required property"),
        (lambda d: d.update(steps=[]), r"steps: \[\] should be non-empty"),
        (lambda d: d["steps"][2].update(action="hamering"), r"steps\[2\]\.action: unknown action 'hamering'; known: hammering, screwing"),
        (lambda d: d["steps"][0].pop("result"), r"steps\[0\]: 'result' is a required property"),
        (lambda d: d["steps"][0].update(tool="hammer"), r"steps\[0\]\.tool: 'inserting' takes no tool"),
        (lambda d: d["steps"][1].update(tool=None), r"steps\[1\]\.tool: 'hammering' needs a tool"),
        (lambda d: d["steps"][1].update(tool="mallet"), r"steps\[1\]\.tool: unknown tool 'mallet'; known: hammer"),
        (lambda d: d["steps"][1].update(tool="bolt"), r"steps\[1\]\.tool: 'bolt' is declared a part"),
        (lambda d: d["steps"][0].update(part="washer"), r"steps\[0\]\.part: unknown part 'washer'; known: baseboard"),
        (lambda d: d["steps"][0].update(reference="hammer"), r"steps\[0\]\.reference: 'hammer' is a tool"),
        (lambda d: d["steps"][0].update(reference="bolt"), r"steps\[0\]: part and reference are both 'bolt'"),
        (lambda d: d["steps"][3].update(reference="cp5"), r"steps\[3\]\.reference: 'cp5' is not created by an earlier step"),
        (lambda d: d["steps"][1].update(result="cp7"), r"steps\[1\]\.result: expected 'cp2'"),
        (lambda d: d["steps"][1].update(result="CP2"), r"steps\[1\]\.result: 'CP2' is not a valid name \(assembled parts are named cp1"),
        (lambda d: d["objects"].update(bolt="widget"), r"objects\.bolt: unknown kind 'widget'; known: part, tool, assembly"),
        (lambda d: d["steps"][0]["state"].update(matrix=[[1, 0, 0], [0, 1, 0], [0, 0, 1]]), r"steps\[0\]\.state\.matrix: expected a 4x4 matrix"),
        (lambda d: d["steps"][0].update(tool=3), r"steps\[0\]\.tool: expected null or a tool name; got 3"),
        (lambda d: d["objects"].update(Bolt="part"), r"objects: 'Bolt' is not a valid name"),
        (lambda d: d["steps"][0]["state"]["matrix"][0].__setitem__(0, 2.0), r"steps\[0\]\.state\.matrix: not a rigid transform"),
        (lambda d: d["steps"][0]["state"]["matrix"][0].__setitem__(3, "43"), r"steps\[0\]\.state\.matrix\[0\]\[3\]: '43' is not of type 'number'"),
        (lambda d: d["steps"][0]["state"].update(translation_mm=[43.001, 0, 0]), r"steps\[0\]\.state\.translation_mm: .* disagrees with matrix"),
        (lambda d: d["steps"][2]["state"].update(euler_deg=[0, 0, 31]), r"steps\[2\]\.state\.euler_deg: .* disagrees with matrix"),
        (lambda d: d["steps"][0]["confidence"].update(action=1.5), r"steps\[0\]\.confidence\.action: expected null or a number in \[0, 1\]; got 1.5"),
        (lambda d: d["steps"][0]["state"]["translation_mm"].__setitem__(1, float("nan")), r"steps\[0\]\.state\.translation_mm\[1\]: not a finite number"),
        (lambda d: d["steps"][0]["confidence"].update(part=float("inf")), r"steps\[0\]\.confidence\.part: not a finite number"),
        (lambda d: d["steps"][0].update(state="identity"), r"steps\[0\]\.state: 'identity' is not of type 'object'"),
    ],
)
def test_rejects_bad_script_with_located_message(paper: dict[str, Any], change, message: str) -> None:
    msg = _err(_mutate(paper, change))
    assert msg.startswith("s.json: error: ")
    assert re.search(message, msg), msg


def test_accepts_euler_in_gimbal_lock_written_another_way(paper: dict[str, Any]) -> None:
    s = AssemblyState.from_components((0.0, 0.0, 0.0), (0.5, np.pi / 2, 0.0))
    st = s.to_json()
    # At theta = +90 deg only psi - phi is defined: shift both by 10 degrees.
    st["euler_deg"] = [float(np.degrees(0.5)) + 10.0, 90.0, 10.0]
    paper["steps"][0]["state"] = st
    assert SkillScript.from_json(paper).steps[0].state.isclose(s, tol_deg=1e-6)


def test_rejects_unreadable_files(tmp_path: Path) -> None:
    cases = {"empty.json": b"  \n", "bad.json": b'{"format": ', "bin.json": b"\xff\x00\x10", "list.json": b"[1, 2]"}
    expected = {"empty.json": "empty file", "bad.json": "invalid JSON at line 1, column 12",
                "bin.json": "not a UTF-8 text file", "list.json": "expected a JSON object"}
    for name, data in cases.items():
        (tmp_path / name).write_bytes(data)
        with pytest.raises(SkillScriptError, match=expected[name]):
            read_skill_script(tmp_path / name)
    with pytest.raises(SkillScriptError, match="no such file"):
        read_skill_script(tmp_path / "missing.json")


def test_write_is_atomic_and_leaves_no_temporary_files(tmp_path: Path) -> None:
    s = read_skill_script(PAPER)
    out = tmp_path / "x" / "s.json"
    write_skill_script(out, s)
    write_skill_script(out, s)
    assert [p.name for p in out.parent.iterdir()] == ["s.json"]
