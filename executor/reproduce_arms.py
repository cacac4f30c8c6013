"""The two-arm table: the paper's assembly planned for both of Baxter's arms and executed, with the
loose parts standing on random sides of the board, often where only one arm reaches them.

Each trial builds the workcell as Table 6 does (baseboard within 3 cm and 15 deg of the
workstation) and puts the bolt, the nut and the screw at random on the left or the right of the
board, 20 to 28 cm to the side; computes which parts each arm reaches (executor.reach), builds
the problem for both grippers with those facts (domains.problem.build_problem), plans it (Fast
Downward), checks the plan's reach before anything moves, and executes it with both arms
(executor.arms: the idle arm parked clear, every motion checked first). A trial succeeds when
every step reaches its postcondition on the simulator's truth. Counted besides: plans that use
both arms, trials where some part is reachable by one arm only, and arm-arm contacts.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from domains.catalogue import Catalogue
from domains.reproduce import Table
from executor.sim.scene import Setup, random_setup

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "domains/assembly/scenarios/paper.json"
DOMAIN = ROOT / "domains/assembly/domain.pddl"
GRIPPERS = ("left-gripper", "right-gripper")
TRIALS = 20
QUICK_TRIALS = 2
#: Where loose parts may stand, relative to the workstation (m): x range, |y| range.
SIDE_X = (-0.06, 0.08)
SIDE_Y = (0.20, 0.28)
#: Smallest distance (m) between two loose parts, and from a part to a tool's rest.
PART_SPACING = 0.05
TOOL_SPACING = 0.09
PLAN_TIMEOUT = 60.0


@dataclass(frozen=True)
class Trial:
    """One trial: its index and its own seed."""

    index: int
    seed: int


def trials(quick: bool, seed: int) -> list[Trial]:
    """20 trials (2 with ``quick``), each with a seed drawn from ``seed``."""
    n = QUICK_TRIALS if quick else TRIALS
    seeds = np.random.SeedSequence([seed, 24]).generate_state(n)
    return [Trial(i, int(s)) for i, s in enumerate(seeds)]


def two_sided_setup(catalogue: Catalogue, objects: list[str], rng: np.random.Generator) -> Setup:
    """Table 6's scene with each loose part moved to a random side of the board (upright, its yaw kept)."""
    setup = random_setup(catalogue, objects, rng)
    placements = {k: np.array(v) for k, v in setup.placements.items()}
    x0 = float(placements["baseboard"][0, 3]) if "baseboard" in placements else 0.65
    rests = [np.asarray(T)[:2, 3] for T in setup.rests.values()]
    taken: list[np.ndarray] = []
    for oid in objects:
        if oid == "baseboard" or catalogue.get(oid).kind != "part":
            continue
        while True:
            side = rng.choice([-1.0, 1.0])
            xy = np.array([x0 + rng.uniform(*SIDE_X), side * rng.uniform(*SIDE_Y)])
            if all(np.linalg.norm(xy - t) >= PART_SPACING for t in taken) and all(
                np.linalg.norm(xy - r) >= TOOL_SPACING for r in rests
            ):
                break
        taken.append(xy)
        placements[oid][:2, 3] = xy
    return Setup(placements=placements, fixed=setup.fixed, rests=setup.rests)


def run(trial: Trial) -> dict[str, Any]:
    """Run one trial; returns success, cause, the arms the plan uses, one-arm parts, arm contacts."""
    from domains.catalogue import load_catalogue
    from domains.errors import ExecutionError
    from domains.problem import build_problem
    from domains.skills import read_skill_script
    from executor import teaching
    from executor.grounding import ground
    from executor.reach import reach_map, scene_objects
    from executor.run import Executor
    from planner.load import load_domain
    from planner.model import Problem
    from planner.reader import load_text
    from planner.solve import plan
    from robots import baxter

    catalogue = load_catalogue()
    script = read_skill_script(SCRIPT)
    prims = teaching.cached(catalogue)
    robot = baxter.load()
    rng = np.random.default_rng(trial.seed)
    setup = two_sided_setup(catalogue, scene_objects(script, catalogue), rng)
    reach = reach_map(robot, catalogue, script, setup.placements, prims).reach
    parts = script.parts()
    one_arm = sorted(p for p in parts if sum(p in reach[g] for g in GRIPPERS) == 1)
    out: dict[str, Any] = {
        "index": trial.index,
        "seed": trial.seed,
        "one_arm_parts": one_arm,
        "unreached": sorted(p for p in parts if not any(p in reach[g] for g in GRIPPERS)),
        "success": False,
        "cause": None,
        "detail": "",
        "arms": [],
        "plan_length": 0,
        "arm_contacts": 0,
        "replanned": 0,
        "refused": 0,
        "sim_time_s": 0.0,
    }
    text = build_problem(script, name="two-arms", grippers=GRIPPERS, reach=reach)
    problem, errors = load_text(text, file="two-arms.pddl")
    assert not errors and isinstance(problem, Problem)
    result = plan(load_domain(DOMAIN), problem, planner="fast-downward", timeout=PLAN_TIMEOUT)
    if result.plan is None:
        return {**out, "cause": "no-plan", "detail": result.status}
    steps = ground(result.plan, script)
    out["plan_length"] = len(steps)
    out["arms"] = sorted({s.arm for s in steps})
    ex = Executor(catalogue, setup, prims, robot=robot, seed=int(rng.integers(2**31)))
    try:
        ex.check_reachable(steps)
    except ExecutionError as err:
        return {**out, "cause": "unreachable", "detail": str(err)}
    report = ex.execute(steps)
    counts = report.extra.get("arms", {})
    failure = report.failure
    return {
        **out,
        "success": bool(report.success),
        "cause": None if failure is None else failure.cause.value,
        "detail": "" if failure is None else f"step {failure.step} {failure.action}: {failure.detail}",
        "arm_contacts": int(counts.get("arm_contacts", 0)),
        "replanned": int(counts.get("replanned", 0)),
        "refused": int(counts.get("refused", 0)),
        "sim_time_s": round(report.sim_time_s, 3),
    }


def summarize(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Success rate, plans using both arms, trials with a one-arm part, arm contacts, causes."""
    n = len(results)
    ok = sum(r["success"] for r in results)
    both = sum(len(r["arms"]) == 2 for r in results)
    one_arm = sum(bool(r["one_arm_parts"]) for r in results)
    contacts = sum(r["arm_contacts"] for r in results)
    causes = Counter(r["cause"] or "inaccurate" for r in results if not r["success"])
    row = {
        "trials": n,
        "success_rate": round(ok / n, 3) if n else 0.0,
        "target": 0.95,
        "plans_using_both_arms": both,
        "trials_with_one_arm_parts": one_arm,
        "arm_contacts": contacts,
        "replanned_motions": sum(r["replanned"] for r in results),
        "failures": dict(sorted(causes.items())),
        "mean_sim_time_s": round(float(np.mean([r["sim_time_s"] for r in results])), 2) if n else 0.0,
    }
    fails = ", ".join(f"{k} {v}" for k, v in row["failures"].items()) or "-"
    lines = [
        "| trials | success | plans using both arms | trials with a one-arm part | arm-arm contacts | failures |",
        "|---|---|---|---|---|---|",
        f"| {n} | {row['success_rate']:.2f} | {both}/{n} | {one_arm}/{n} | {contacts} | {fails} |",
    ]
    return {"table": "two-arms", **row, "markdown": "\n".join(lines)}


def plot(summary: dict[str, Any], out_dir: Path) -> list[Path]:
    """Bar chart: success rate, share of plans using both arms and of trials with a one-arm part (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    n = max(1, int(summary["trials"]))
    labels = ["success", "plans using\nboth arms", "trials with a\none-arm part"]
    values = [summary["success_rate"], summary["plans_using_both_arms"] / n, summary["trials_with_one_arm_parts"] / n]
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.bar(range(3), values, 0.5, color=["#c0392b", "#2c7fb8", "#7f7f7f"])
    ax.axhline(0.95, color="k", ls="--", lw=0.8, label="target 0.95")
    ax.set_xticks(range(3), labels, fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_title(f"Two arms: {summary['trials']} random scenes, {summary['arm_contacts']} arm-arm contacts")
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    path = out_dir / "two-arms.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [path]


TWO_ARMS = Table(name="two-arms", trials=trials, run=run, summarize=summarize, plot=plot)
