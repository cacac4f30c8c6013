"""Table 6 protocol: trial specs, summary and plot (the simulation itself is exercised in test_run)."""

from __future__ import annotations

from executor.reproduce import TABLE6, TRIALS


def test_trials_are_seeded_and_cover_the_five_scripts():
    a, b = TABLE6.trials(False, 0), TABLE6.trials(False, 0)
    assert a == b and len(a) == 5 * TRIALS
    assert {t.script for t in a} == {1, 2, 3, 4, 5}
    assert len({t.seed for t in a}) == len(a)
    assert TABLE6.trials(False, 1) != a


def test_summary_counts_failure_causes_beside_the_paper(tmp_path):
    results = [
        {"script": 1, "success": True, "cause": None, "attempts": 1, "sim_time_s": 10.0},
        {"script": 1, "success": False, "cause": "torque", "attempts": 2, "sim_time_s": 5.0},
        {"script": 4, "success": True, "cause": None, "attempts": 8, "sim_time_s": 60.0},
    ]
    s = TABLE6.summarize(results)
    one = s["scripts"][0]
    assert one == {
        **one,
        "script": 1,
        "action": "inserting",
        "trials": 2,
        "success_rate": 0.5,
        "paper": 0.70,
        "failures": {"torque": 1},
    }
    assert s["scripts"][1]["action"] == "screwing" and s["scripts"][1]["paper"] == 0.60
    assert "| 1 | inserting | bolt | 2 | 0.50 | 0.70 | torque 1 |" in s["markdown"]
    paths = TABLE6.plot(s, tmp_path)
    assert paths and paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
