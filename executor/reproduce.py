"""Table 6 of the paper: success rate of the robot's five scripts, 20 trials each.

Each trial builds the workcell with the baseboard and the parts in seeded random poses, lets the
operator put the parts in the state the script starts from (the earlier scripts' results), mounts
the tool, and runs the script on the simulated Baxter with marker-tracking noise. A trial
succeeds when the step reports success (true final state within tolerance of S'i); failures are
counted by cause. The tolerances are executor.tolerances.TOLERANCES (success on the simulator's
truth; the robot's own check on its observation), stated in the summary; a trial the robot
believed done with the truth outside is a ``perception`` failure.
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
#: Attempts the paper reports for a script (section 5: three strikes in Fig. 25, eight turns).
PAPER_ATTEMPTS = {2: 3.0, 4: 8.0}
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
    """Per script: trials, success rate at the tolerance, failure causes, mean attempts beside the
    paper's, the true final errors (mean, max); markdown beside the paper."""
    from executor.tolerances import TOLERANCES

    rows: list[dict[str, Any]] = []
    for number, action, part, _ref, paper in SCRIPTS:
        rs = [r for r in results if r["script"] == number]
        if not rs:
            continue
        ok = [r for r in rs if r["success"]]
        causes = Counter(r["cause"] or "inaccurate" for r in rs if not r["success"])
        mm = [float(r["error_mm"]) for r in rs if r.get("error_mm") is not None]
        deg = [float(r["error_deg"]) for r in rs if r.get("error_deg") is not None]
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
                "perception_failures": causes.get("perception", 0),
                "mean_attempts": round(float(np.mean([r["attempts"] for r in rs])), 2),
                "paper_attempts": PAPER_ATTEMPTS.get(number),
                "error_mm": _spread(mm),
                "error_deg": _spread(deg),
                "errors": {"mm": mm, "deg": deg},  # per trial, for the histogram
                "mean_sim_time_s": round(float(np.mean([r["sim_time_s"] for r in rs])), 2),
            }
        )
    tol = TOLERANCES
    lines = [
        f"Success: the simulator's true final state within {tol.true_mm:g} mm and {tol.true_deg:g} deg "
        f"of S'i; the robot's own check: observed within {tol.observed_mm:g} mm and "
        f"{tol.observed_deg:g} deg ({tol.check_observations} observations averaged).",
        "",
        "| script | action | part | trials | success (ours) | paper | failures | attempts (paper) "
        "| error mm mean / max | error deg mean / max |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        fails = ", ".join(f"{k} {v}" for k, v in r["failures"].items()) or "-"
        pa = "-" if r["paper_attempts"] is None else f"{r['paper_attempts']:.0f}"
        lines.append(
            f"| {r['script']} | {r['action']} | {r['part']} | {r['trials']} | {r['success_rate']:.2f} "
            f"| {r['paper']:.2f} | {fails} | {r['mean_attempts']:.1f} ({pa}) "
            f"| {r['error_mm']['mean']:.2f} / {r['error_mm']['max']:.2f} "
            f"| {r['error_deg']['mean']:.2f} / {r['error_deg']['max']:.2f} |"
        )
    return {"table": "table6", "tolerances": tol.to_json(), "scripts": rows, "markdown": "\n".join(lines)}


def _spread(values: list[float]) -> dict[str, float]:
    """Mean and max of the true final errors (0 when there are none)."""
    if not values:
        return {"mean": 0.0, "max": 0.0}
    return {"mean": round(float(np.mean(values)), 3), "max": round(float(np.max(values)), 3)}


def plot(summary: dict[str, Any], out_dir: Path) -> list[Path]:
    """Bar chart of success rates, ours beside the paper's; histograms of the true final errors (PNG)."""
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
    tol = summary.get("tolerances") or {}
    ax.set_title(
        f"Table 6: script implementation success (true state within {tol.get('true_mm', '?')} mm, "
        f"{tol.get('true_deg', '?')} deg)",
        fontsize=9,
    )
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    path = out_dir / "table6.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [path, _plot_errors(rows, tol, out_dir / "table6-errors.png")]


def _plot_errors(rows: list[dict[str, Any]], tol: dict[str, Any], path: Path) -> Path:
    """Histograms of the true final errors (mm, deg) per script, with the tolerance."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(8, 3.2))
    for ax, unit, limit in ((axes[0], "mm", tol.get("true_mm")), (axes[1], "deg", tol.get("true_deg"))):
        data = [list(r.get("errors", {}).get(unit, [])) for r in rows]
        top = max([max(d) for d in data if d] + [float(limit or 1.0)]) * 1.05
        labels = [f"script {r['script']}" for r in rows]
        ax.hist(data, bins=np.linspace(0.0, top, 16), stacked=True, label=labels)
        if limit is not None:
            ax.axvline(float(limit), color="k", ls="--", lw=0.8, label="tolerance")
        ax.set_xlabel(f"true final error ({unit})")
        ax.set_ylabel("trials")
    axes[1].legend(fontsize=7)
    fig.suptitle("Table 6: true final errors against S'i", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


TABLE6 = Table(name="table6", trials=trials, run=run, summarize=summarize, plot=plot)
