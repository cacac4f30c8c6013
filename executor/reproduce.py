"""Table 6 of the paper: success rate of the robot's five scripts, 20 trials each.

Each trial builds the workcell with the baseboard and the parts in seeded random poses, lets the
operator put the parts in the state the script starts from (the earlier scripts' results), mounts
the tool, and runs the script on the simulated Baxter with marker-tracking noise. A trial
succeeds when the step reports success (true final state within tolerance of S'i); failures are
counted by cause.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from domains.reproduce import Table

#: The paper's five robot scripts (section 5): action, part, reference, paper success rate.
SCRIPTS = (
    (1, "inserting", "bolt", "baseboard", 0.70),
    (2, "hammering", "bolt", "baseboard", 0.90),
    (3, "inserting", "screw", "cp4", 0.80),
    (4, "screwing", "screw", "cp4", 0.60),
    (5, "wrenching", "bolt", "baseboard", 0.75),
)
TOOLS = {"hammering": "hammer", "wrenching": "wrench", "screwing": "screwdriver"}
#: What the operator has assembled before each script: (part, index of the scenario step whose state it has).
PRECONDITIONS = {
    1: (),
    2: (("bolt", 0),),
    3: (("bolt", 2), ("nut", 3)),
    4: (("bolt", 2), ("nut", 3), ("screw", 4)),
    5: (("bolt", 1),),
}
OBJECTS = ("baseboard", "bolt", "nut", "screw", "hammer", "wrench", "screwdriver")
TRIALS = 20
QUICK_TRIALS = 2


@dataclass(frozen=True)
class Trial:
    """One trial: script number (1-5), its index among the script's trials, and its own seed."""

    script: int
    index: int
    seed: int


def trials(quick: bool, seed: int) -> list[Trial]:
    """20 trials per script (2 with ``quick``), each with a seed drawn from ``seed``."""
    n = QUICK_TRIALS if quick else TRIALS
    seeds = np.random.SeedSequence(seed).generate_state(len(SCRIPTS) * n)
    return [Trial(s[0], i, int(seeds[k * n + i])) for k, s in enumerate(SCRIPTS) for i in range(n)]


def run(trial: Trial) -> dict[str, Any]:
    """Run one trial; returns success, cause, attempts, final error and simulated time."""
    from domains.catalogue import load_catalogue
    from domains.skills import read_skill_script
    from executor import teaching
    from executor.grounding import ground
    from executor.run import Executor
    from executor.sim.scene import random_setup
    from planner.plans import parse_plan
    from robots import baxter

    number, action, part, ref, _ = SCRIPTS[trial.script - 1]
    catalogue = load_catalogue()
    script = read_skill_script(
        Path(__file__).resolve().parents[1] / "domains/assembly/scenarios/paper.json"
    )
    rng = np.random.default_rng(trial.seed)
    setup = random_setup(catalogue, OBJECTS, rng)
    ex = Executor(
        catalogue,
        setup,
        teaching.cached(catalogue),
        robot=baxter.load(),
        seed=int(rng.integers(2**31)),
    )
    for p, k in PRECONDITIONS[number]:
        ex.place(
            p, script.base_of(script.steps[k].reference), np.asarray(script.steps[k].state.matrix)
        )
    lines = []
    tool = TOOLS.get(action)
    if tool is not None:
        lines.append(f"(mount-tool {tool} left-gripper workstation)")
        lines.append(f"({action} {part} {ref} {tool} left-gripper)")
    else:
        lines.append(f"({action} {part} {ref} left-gripper)")
    report = ex.execute(ground(parse_plan("\n".join(lines)), script))
    step = report.steps[-1]
    return {
        "script": number,
        "index": trial.index,
        "seed": trial.seed,
        "success": bool(step.success),
        "cause": None if step.cause is None else str(step.cause),
        "attempts": step.attempts,
        "error_mm": step.error_mm,
        "error_deg": step.error_deg,
        "sim_time_s": round(report.sim_time_s, 3),
    }


def summarize(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Per script: trials, success rate, failure causes, mean attempts; markdown beside the paper."""
    rows: list[dict[str, Any]] = []
    for number, action, part, _ref, paper in SCRIPTS:
        rs = [r for r in results if r["script"] == number]
        if not rs:
            continue
        ok = [r for r in rs if r["success"]]
        causes = Counter(r["cause"] or "inaccurate" for r in rs if not r["success"])
        rows.append(
            {
                "script": number,
                "action": action,
                "part": part,
                "trials": len(rs),
                "success_rate": round(len(ok) / len(rs), 3),
                "paper": paper,
                "target": 0.95,
                "failures": dict(sorted(causes.items())),
                "mean_attempts": round(float(np.mean([r["attempts"] for r in rs])), 2),
                "mean_sim_time_s": round(float(np.mean([r["sim_time_s"] for r in rs])), 2),
            }
        )
    lines = [
        "| script | action | part | trials | success (ours) | paper | failures | attempts |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        fails = ", ".join(f"{k} {v}" for k, v in r["failures"].items()) or "-"
        lines.append(
            f"| {r['script']} | {r['action']} | {r['part']} | {r['trials']} | {r['success_rate']:.2f} "
            f"| {r['paper']:.2f} | {fails} | {r['mean_attempts']:.1f} |"
        )
    return {"table": "table6", "scripts": rows, "markdown": "\n".join(lines)}


def plot(summary: dict[str, Any], out_dir: Path) -> list[Path]:
    """Bar chart of success rates, ours beside the paper's (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = summary["scripts"]
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.bar(x - 0.2, [r["paper"] for r in rows], 0.4, label="paper (real Baxter)", color="#999999")
    ax.bar(
        x + 0.2,
        [r["success_rate"] for r in rows],
        0.4,
        label="ours (simulated Baxter)",
        color="#c0392b",
    )
    ax.axhline(0.95, color="k", ls="--", lw=0.8, label="target 0.95")
    ax.set_xticks(x, [f"{r['script']}: {r['action']}\n{r['part']}" for r in rows], fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate")
    ax.set_title("Table 6: script implementation success")
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    path = out_dir / "table6.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [path]


TABLE6 = Table(name="table6", trials=trials, run=run, summarize=summarize, plot=plot)
