"""The two-arm table's protocol: seeded trials, parts on either side of the board, the summary."""

from __future__ import annotations

import numpy as np

from domains.catalogue import load_catalogue
from domains.skills import read_skill_script
from executor.reach import scene_objects
from executor.reproduce_arms import (
    PART_SPACING,
    SCRIPT,
    SIDE_Y,
    TOOL_SPACING,
    TRIALS,
    TWO_ARMS,
    two_sided_setup,
)


def test_trials_are_seeded_and_distinct() -> None:
    a = TWO_ARMS.trials(False, 0)
    assert a == TWO_ARMS.trials(False, 0) and len(a) == TRIALS
    assert len({t.seed for t in a}) == TRIALS
    assert TWO_ARMS.trials(False, 1) != a
    assert len(TWO_ARMS.trials(True, 0)) < TRIALS


def test_loose_parts_stand_beside_the_board_apart_from_each_other_and_the_tools() -> None:
    cat = load_catalogue()
    objects = scene_objects(read_skill_script(SCRIPT), cat)
    sides = []
    for seed in range(8):
        a = two_sided_setup(cat, objects, np.random.default_rng(seed))
        b = two_sided_setup(cat, objects, np.random.default_rng(seed))
        assert all(np.array_equal(a.placements[k], b.placements[k]) for k in a.placements)
        parts = [o for o in objects if o != "baseboard" and cat.get(o).kind == "part"]
        xy = {p: np.asarray(a.placements[p])[:2, 3] for p in parts}
        for p, v in xy.items():
            assert SIDE_Y[0] - 1e-9 <= abs(v[1]) <= SIDE_Y[1] + 1e-9
            assert np.allclose(np.asarray(a.placements[p])[:3, 2], [0.0, 0.0, 1.0], atol=1e-6)  # upright
            assert all(np.linalg.norm(v - np.asarray(r)[:2, 3]) >= TOOL_SPACING for r in a.rests.values())
            sides.append(np.sign(v[1]))
        for i, p in enumerate(parts):
            for q in parts[i + 1:]:
                assert np.linalg.norm(xy[p] - xy[q]) >= PART_SPACING
    assert set(sides) == {-1.0, 1.0}  # both sides occur


def test_summary_counts_both_arm_plans_one_arm_parts_and_contacts(tmp_path) -> None:  # type: ignore[no-untyped-def]
    base = {"replanned": 0, "refused": 0, "sim_time_s": 100.0, "unreached": []}
    results = [
        {**base, "success": True, "cause": None, "arms": ["left", "right"], "one_arm_parts": ["nut"], "arm_contacts": 0},
        {**base, "success": True, "cause": None, "arms": ["left"], "one_arm_parts": [], "arm_contacts": 0},
        {**base, "success": False, "cause": "collision", "arms": ["left", "right"], "one_arm_parts": ["bolt"], "arm_contacts": 2},
        {**base, "success": False, "cause": None, "arms": ["right"], "one_arm_parts": [], "arm_contacts": 0},
    ]
    s = TWO_ARMS.summarize(results)
    assert s["trials"] == 4 and s["success_rate"] == 0.5
    assert s["plans_using_both_arms"] == 2 and s["trials_with_one_arm_parts"] == 2
    assert s["arm_contacts"] == 2 and s["failures"] == {"collision": 1, "inaccurate": 1}
    assert "| 4 | 0.50 | 2/4 | 2/4 | 2 | collision 1, inaccurate 1 |" in s["markdown"]
    paths = TWO_ARMS.plot(s, tmp_path)
    assert paths and paths[0].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
