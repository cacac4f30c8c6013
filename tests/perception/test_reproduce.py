"""perception.reproduce: the Table protocols' shape, determinism and summaries."""

from __future__ import annotations

import pickle
from pathlib import Path

import pytest

from domains.reproduce import Table
from perception.reproduce import PAPER_TABLE5_RMS_MM, STATES, STEPS, TABLE1, TABLE5


def test_tables_have_the_common_shape_and_picklable_trials() -> None:
    for table in (TABLE1, TABLE5, STATES):
        assert isinstance(table, Table)
        specs = table.trials(True, 3)
        assert specs == table.trials(True, 3)  # same seed, same trials
        assert specs != table.trials(True, 4)
        assert pickle.loads(pickle.dumps(specs)) == specs
        assert len({s.seed for s in specs}) == len(specs)  # each carries its own seed


def test_full_protocols_have_paper_sizes() -> None:
    assert len(TABLE5.trials(False, 0)) == 10
    full = TABLE1.trials(False, 0)
    assert len(full) == 11 * 100
    assert {s.condition for s in full} == {"plain", "occlusion", "clutter"}
    assert len(TABLE1.trials(True, 0)) < 20


def _fake_step(k: int, err: float) -> dict:
    return {
        "step": k + 1, "action": STEPS[k][2], "part": STEPS[k][1], "reference": STEPS[k][0],
        "rms_mm": 1.0 + k / 10, "fitness": 0.9, "translation_mm": [1.0, 2.0, 3.0],
        "euler_deg": [0.0, 0.0, 1.0], "truth_translation_mm": [1.0, 2.0, 3.0],
        "truth_euler_deg": [0.0, 0.0, 0.0], "translation_error_mm": err, "rotation_error_deg": err,
    }


def test_table5_summary_reports_rms_beside_paper_and_target_counts(tmp_path: Path) -> None:
    results = [{"steps": [_fake_step(k, e) for k in range(6)]} for e in (1.0, 5.0)]
    s = TABLE5.summarize(results)
    assert [r["paper_rms_mm"] for r in s["rows"]] == PAPER_TABLE5_RMS_MM
    assert s["rows"][2]["rms_mm"] == pytest.approx(1.2)
    assert all(r["within_target"] == 1 for r in s["rows"])
    assert "1.28" in s["markdown"] and "2.462" in s["markdown"]
    paths = TABLE5.plot(s, tmp_path)
    assert paths and all(p.suffix == ".png" and p.stat().st_size > 0 for p in paths)
    st = STATES.summarize(results)
    assert st["rows"][0]["paper"][0] == 43.2 and "S6" in st["markdown"]


def test_table1_summary_counts_accuracy_and_board_false_positives(tmp_path: Path) -> None:
    results = [
        {"object": "bolt", "correct": True, "board_false_positive": False},
        {"object": "bolt", "correct": False, "board_false_positive": True},
        {"object": "nut", "correct": True, "board_false_positive": False},
    ]
    s = TABLE1.summarize(results)
    rows = {r["object"]: r for r in s["rows"]}
    assert rows["bolt"]["accuracy"] == 0.5 and rows["nut"]["accuracy"] == 1.0
    assert s["board_false_positives"] == 1
    assert TABLE1.plot(s, tmp_path)[0].exists()


@pytest.mark.slow
def test_one_table1_trial_recognises_its_object() -> None:
    spec = TABLE1.trials(True, 0)[0]
    result = TABLE1.run(spec)
    assert result == TABLE1.run(spec)  # deterministic
    assert result["correct"]


def test_table1_counts_the_target_found_beside_its_occluder() -> None:
    # Trial 130: the occluding nut stands beside the g-clamp; its detection's centre lies
    # nearer the g-clamp's mesh centre than the g-clamp's own (a partial view's) centroid.
    result = TABLE1.run(TABLE1.trials(False, 0)[130])
    assert result["on_target"] == ["g-clamp"] and result["correct"], result


def test_table1_false_detections_by_ground_truth_association() -> None:
    from perception.reproduce import _false_detections

    truth = ["baseboard", None, None]  # the target board and two red blocks
    # A second board on a red block in the board's own scene is a distractor taken for it.
    assert _false_detections(["baseboard", "baseboard"], [0, 1], truth) == ["baseboard"]
    # A second instance on the same body is false too; nothing on a body is false.
    assert _false_detections(["baseboard", "baseboard", "nut"], [0, 0, -1], truth) == ["baseboard", "nut"]
    # The occluding nut on its own body is true.
    assert _false_detections(["saw", "nut"], [0, 1], ["saw", "nut"]) == []
