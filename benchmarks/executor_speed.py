"""Real-time factor of a full execution of the paper's scenario on the simulated Baxter (no rendering).

Runs the six actions of the paper's script (inserting bolt, hammering, wrenching, aligning nut,
inserting screw, screwing; with the operator's tool mounts) and prints simulated time, wall time
and their ratio per trial. Usage: .venv/bin/python benchmarks/executor_speed.py [TRIALS]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path and benchmarks/perception.py would
# shadow the `perception` package: put the repository root there instead.
sys.path[:1] = [str(Path(__file__).resolve().parents[1])]

import numpy as np  # noqa: E402

from domains.catalogue import load_catalogue  # noqa: E402
from domains.skills import read_skill_script  # noqa: E402
from executor import teaching  # noqa: E402
from executor.grounding import ground  # noqa: E402
from executor.run import Executor  # noqa: E402
from executor.sim.scene import random_setup  # noqa: E402
from planner.plans import parse_plan  # noqa: E402
from robots import baxter  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PLAN = """(inserting bolt baseboard left-gripper)
(mount-tool hammer left-gripper workstation)
(hammering bolt baseboard hammer left-gripper)
(unmount-tool hammer left-gripper workstation)
(mount-tool wrench left-gripper workstation)
(wrenching bolt baseboard wrench left-gripper)
(unmount-tool wrench left-gripper workstation)
(aligning nut cp3 left-gripper)
(inserting screw cp4 left-gripper)
(mount-tool screwdriver left-gripper workstation)
(screwing screw cp4 screwdriver left-gripper)
"""


def main(trials: int = 1) -> None:
    cat = load_catalogue()
    script = read_skill_script(ROOT / "domains/assembly/scenarios/paper.json")
    prims = teaching.cached(cat)
    steps = ground(parse_plan(PLAN), script)
    objects = ["baseboard", "bolt", "nut", "screw", "hammer", "wrench", "screwdriver"]
    print("| trial | success | skill attempts | sim time (s) | wall time (s) | real-time factor |")
    print("|---|---|---|---|---|---|")
    for k in range(trials):
        rng = np.random.default_rng([0, k])
        t0 = time.perf_counter()
        ex = Executor(cat, random_setup(cat, objects, rng), prims, robot=baxter.load(), seed=k)
        rep = ex.execute(steps)
        wall = time.perf_counter() - t0
        attempts = sum(s.attempts for s in rep.steps if s.action not in ("mount-tool", "unmount-tool"))
        print(f"| {k} | {rep.success} | {attempts} | {rep.sim_time_s:.1f} | {wall:.1f} | {rep.sim_time_s / wall:.2f} |")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 1)
