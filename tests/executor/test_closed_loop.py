"""The closed loop in the simulator: a fault injected, observed, replanned, and the goal on the truth (slow)."""

from __future__ import annotations

import pytest

from executor.reproduce_faults import WINDOWS, Trial, run
from executor.sim.faults import Fault


@pytest.mark.slow
@pytest.mark.parametrize(("fault", "window"), [(Fault.TOOL_DROP, 0), (Fault.SLIP, 1), (Fault.MISSING, 0)])
def test_a_faults_trial_recovers_and_believes_nothing_false(fault, window):
    r = run(Trial(fault.value, window, 0, 7))
    assert r["faults"], "the fault fired"
    assert r["lost"] == []
    assert r["recovered"], r["detail"]
    if fault == Fault.MISSING:
        assert r["stop"] == "no-plan" and WINDOWS[fault][window][2][1] in r["detail"]
    else:
        assert r["replans"] >= 1 and r["audit_valid"], r["audit"]
