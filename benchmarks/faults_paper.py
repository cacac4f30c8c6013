"""The full paper plan closed loop, with no fault and then one fault of each recoverable class.

Plans paper-two-arms.pddl (both arms, the reach facts of the default scene) with the planner
front end, then runs the plan with replanning (executor.recovery.execute_replanning, the code
`pad execute --replan --fault NAME@STEP` runs) in the scene of seed S, once without a fault and
once per fault: goal reached on the simulator's truth, the audit of the executed sequence
against the original problem (every hard constraint), the replans and the time of each
(observe + problem + plan, wall and CPU), the sim and wall time of the run.

With ``--replans N`` it only times replanning the whole task from the start, in the scenes of
seeds 0..N-1 (nothing moves): observe + problem + plan, twice per scene (the first look computes
the reach IK, the second reuses its answers), wall and CPU.

Usage: .venv/bin/python benchmarks/faults_paper.py [SEED] [--json FILE] [--replans N]
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path and benchmarks/perception.py would
# shadow the `perception` package: put the repository root there instead.
sys.path[:1] = [str(Path(__file__).resolve().parents[1])]

from domains.catalogue import load_catalogue  # noqa: E402
from domains.skills import read_skill_script  # noqa: E402
from executor import teaching  # noqa: E402
from executor.execution import prepare  # noqa: E402
from executor.recovery import execute_replanning  # noqa: E402
from executor.sim.faults import parse_fault  # noqa: E402
from planner.load import load_task  # noqa: E402
from planner.solve import plan as solve  # noqa: E402
from robots import baxter  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DOMAIN = ROOT / "domains/assembly/domain.pddl"
PROBLEM = ROOT / "domains/assembly/problems/paper-two-arms.pddl"
SCRIPT = ROOT / "domains/assembly/scenarios/paper.json"
#: Per recoverable fault class, the plan step (action, part or tool) it is injected at.
AT = {
    "slip": ("aligning", "nut"),
    "push": ("inserting", "bolt"),
    "tool-drop": ("mount-tool", "wrench"),
    "out-of-reach": ("inserting", "screw"),
    "undone": ("hammering", "bolt"),
}


def replan_times(scenes: int) -> None:
    """Time a replan of the whole paper task from the start in ``scenes`` scenes (see the module doc)."""
    import numpy as np

    from executor.closed_loop import ClosedLoop
    from executor.reach import scene_objects
    from executor.run import Executor
    from executor.sim.scene import random_setup

    domain, problem = load_task(DOMAIN, PROBLEM)
    script = read_skill_script(SCRIPT)
    cat = load_catalogue()
    prims = teaching.cached(cat)
    robot = baxter.load()
    rows = []
    for seed in range(scenes):
        rng = np.random.default_rng(seed)
        setup = random_setup(cat, scene_objects(script, cat), rng)
        loop = ClosedLoop(Executor(cat, setup, prims, robot=robot, seed=int(rng.integers(2**31))), domain, problem, script)
        for look in ("first", "again"):
            belief = loop.look()
            steps = loop._replan("timing", [belief], belief, 0) or []
            t = loop.replans[-1].time_s
            rows.append(t)
            print(f"  scene {seed} ({look} look): {len(steps)} steps; observe {t['observe']:.2f} s, problem "
                  f"{t['problem']:.3f} s, plan {t['plan']:.2f} s; total {t['total']:.2f} s wall, {t['cpu']:.2f} s CPU")
    tot, cpu = [r["total"] for r in rows], [r["cpu"] for r in rows]
    print(f"replan: {min(tot):.2f}-{max(tot):.2f} s wall, {min(cpu):.2f}-{max(cpu):.2f} s CPU (target < 2 s)")


def main(seed: int = 0, out: Path | None = None) -> None:
    domain, problem = load_task(DOMAIN, PROBLEM)
    t0 = time.perf_counter()
    result = solve(domain, problem, timeout=60.0)
    assert result.plan is not None, result.status
    print(f"plan of {len(result.plan.steps)} steps in {time.perf_counter() - t0:.2f} s")
    script = read_skill_script(SCRIPT)
    cat = load_catalogue()
    task = prepare(result.plan, script, cat, lambda: teaching.cached(cat))
    robot = baxter.load()
    rows = []
    for name in ("none", *AT):
        spec = None
        if name != "none":
            action, subject = AT[name]
            k = next(i for i, s in enumerate(task.steps, start=1) if s.action == action and subject in (s.part, s.tool))
            spec = parse_fault(f"{name}@{k}", task.steps)
        t1 = time.perf_counter()
        report = execute_replanning(task, domain, problem, script, result.plan, robot, seed=seed, fault=spec)[0]
        loop = report.extra["replanning"]
        broken = [c["constraint"] for c in loop["audit"]["constraints"] if not c["holds"]]
        rows.append({
            "fault": "none" if spec is None else str(spec),
            "success": report.success,
            "goal_true": loop["goal_true"],
            "audit_valid": loop["audit"]["valid"],
            "constraints": len(loop["audit"]["constraints"]),
            "constraints_broken": broken,
            "lost": loop["lost"],
            "replans": len(loop["replans"]),
            "replan_s": [r["time_s"]["total"] for r in loop["replans"]],
            "replan_cpu_s": [r["time_s"]["cpu"] for r in loop["replans"]],
            "executed": len(loop["executed"]),
            "faults": [f["detail"] for f in loop["faults"]],
            "stop": loop["stop"],
            "sim_s": round(report.sim_time_s, 1),
            "wall_s": round(time.perf_counter() - t1, 1),
        })
        r = rows[-1]
        print(f"  {r['fault']}: goal {r['goal_true']}, audit {r['audit_valid']}, {r['replans']} replans "
              f"{r['replan_s']} s, {r['wall_s']} s wall; {'; '.join(r['faults'])}", flush=True)
    print()
    print("| fault | goal reached (truth) | audit: hard constraints | lost | replans | replan s (wall / CPU, max) "
          "| executed steps | sim s | wall s |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        cons = f"{r['constraints'] - len(r['constraints_broken'])}/{r['constraints']} hold"
        cons += "" if r["audit_valid"] else " (audit invalid)"
        ws = f"{max(r['replan_s']):.2f} / {max(r['replan_cpu_s']):.2f}" if r["replan_s"] else "-"
        print(f"| {r['fault']} | {'yes' if r['goal_true'] else 'NO'} | {cons} | {len(r['lost'])} | {r['replans']} "
              f"| {ws} | {r['executed']} | {r['sim_s']} | {r['wall_s']} |")
    if out is not None:
        out.write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    args = sys.argv[1:]
    json_out = None
    if "--json" in args:
        i = args.index("--json")
        json_out = Path(args[i + 1])
        del args[i : i + 2]
    if "--replans" in args:
        i = args.index("--replans")
        replan_times(int(args[i + 1]))
    else:
        main(int(args[0]) if args else 0, json_out)
