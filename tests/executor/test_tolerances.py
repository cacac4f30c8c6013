"""The executor's tolerances: one place, checked, stated in reports; seated parts stay put."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from domains.catalogue import load_catalogue
from domains.se3 import inv_T, trans
from domains.skills import read_skill_script
from executor.reproduce import TABLE6
from executor.run import Executor
from executor.sim.scene import random_setup
from executor.tolerances import TOLERANCES, Tolerances

PAPER = Path(__file__).resolve().parents[2] / "domains/assembly/scenarios/paper.json"


def test_success_is_judged_at_3mm_3deg_and_the_check_keeps_a_margin():
    t = TOLERANCES
    assert (t.true_mm, t.true_deg) == (3.0, 3.0)
    assert t.observed_mm < t.true_mm and t.observed_deg < t.true_deg and t.check_observations > 1
    assert t.to_json()["true_mm"] == 3.0
    for bad in ({"true_mm": float("nan")}, {"observed_deg": -1.0}, {"true_deg": float("inf")}, {"check_observations": 0}):
        with pytest.raises(ValueError):
            Tolerances(**bad)


def test_a_seated_part_keeps_its_depth():
    """Friction holds a seated part's weight (MuJoCo's soft friction loss alone lets it creep)."""
    cat, script = load_catalogue(), read_skill_script(PAPER)
    # the robot-less world's floor is at z = 0: the board stands on it
    setup = random_setup(cat, ["baseboard", "bolt"], np.random.default_rng(0), workstation=trans(0.65, 0.0, 0.0))
    ex = Executor(cat, setup, {}, robot=None)
    S1 = np.asarray(script.steps[0].state.matrix)
    assert ex.place("bolt", "baseboard", S1)
    z0 = (inv_T(ex.world.pose("baseboard")) @ ex.world.pose("bolt"))[2, 3]
    ex.cell.hold("left", 1.0)
    z1 = (inv_T(ex.world.pose("baseboard")) @ ex.world.pose("bolt"))[2, 3]
    assert abs(z1 - z0) < 5e-5 and abs(z0 - S1[2, 3]) < 5e-5
    ex.world.unseat("bolt")  # free again: it falls through its clearance hole
    ex.cell.hold("left", 0.3)
    assert (inv_T(ex.world.pose("baseboard")) @ ex.world.pose("bolt"))[2, 3] < z0 - 0.005


def test_table6_states_the_tolerance_errors_and_perception_failures(tmp_path):
    results = [
        {"script": 1, "success": True, "cause": None, "attempts": 1, "sim_time_s": 9.0, "error_mm": 0.4, "error_deg": 0.3},
        {"script": 1, "success": False, "cause": "perception", "attempts": 2, "sim_time_s": 9.0, "error_mm": 3.4, "error_deg": 0.2},
        {"script": 4, "success": True, "cause": None, "attempts": 9, "sim_time_s": 80.0, "error_mm": 0.1, "error_deg": 1.8},
    ]
    s = TABLE6.summarize(results)
    one, four = s["scripts"]
    assert s["tolerances"] == TOLERANCES.to_json()
    assert one["perception_failures"] == 1 and one["error_mm"] == {"mean": 1.9, "max": 3.4}
    assert four["paper_attempts"] == 8.0 and four["mean_attempts"] == 9.0
    assert "within 3 mm and 3 deg" in s["markdown"] and "9.0 (8)" in s["markdown"]
    paths = TABLE6.plot(s, tmp_path)
    assert [p.name for p in paths] == ["table6.png", "table6-errors.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)
