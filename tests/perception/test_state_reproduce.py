"""perception.reproduce STATES: the Eq. 18-23 table and its PNG."""

from __future__ import annotations

from pathlib import Path

from perception.reproduce import STATES, STEPS


def _fake_results(n: int) -> list[dict[str, object]]:
    steps = [
        {"translation_mm": [43.0 + r, 0.0, -34.0 * (k > 0)], "euler_deg": [0.1 * r, 0.0, 30.0 * (k == 2)],
         "truth_translation_mm": [43.0, 0.0, -34.0 * (k > 0)], "truth_euler_deg": [0.0, 0.0, 30.0 * (k == 2)]}
        for k in range(len(STEPS)) for r in [0]
    ]
    return [{"index": r, "steps": [dict(s, translation_mm=[v + r for v in s["translation_mm"]]) for s in steps]}
            for r in range(n)]


def test_states_summary_and_png(tmp_path: Path) -> None:
    s = STATES.summarize(_fake_results(3))
    assert [r["state"] for r in s["rows"]] == [f"S{k + 1}" for k in range(len(STEPS))]
    assert s["rows"][0]["ours"][0] == 44.0  # mean of 43, 44, 45
    assert "| S3 |" in s["markdown"]
    paths = STATES.plot(s, tmp_path)
    assert [p.name for p in paths] == ["states.png"]
    assert paths[0].stat().st_size > 5000
