"""The faults table (``pad reproduce faults``) and Table 6 with replanning (``table6-replan``).

A faults trial runs a *window* of the paper's assembly (script steps a..b), as Table 6 runs one
script: the workcell is built with the baseboard and the parts in seeded random poses (Table 6's
scene and marker noise), the operator puts the parts in the states the steps before a reach, the
robot looks at the cell, and the window's problem is paper-two-arms' with that observed
``:init`` and the goal of steps 1..b (both arms, reach facts from the geometry). Its plan comes
from the planner front end; one fault is injected at the window plan's step that the class
names, and the plan runs closed loop (executor.closed_loop).

- **recovered**: the goal holds on the simulator's truth at the end (executor.observe's
  classification of the true poses at the success tolerance); for ``missing``, the run stops
  with no plan, naming the missing part among the unseen objects and an unreachable goal on it.
- **lost**: the run ends with the robot believing a fact the truth contradicts (must be 0).
- **audit**: the executed sequence satisfies the window problem's preconditions, hard
  constraints and goal over the observed states (executor.audit).

Table 6 with replanning runs Table 6's trials (same seeds, scenes, operator placements and
plans, the left arm of paper.pddl) closed loop: success is the script's goal on the truth.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from domains.reproduce import Table
from executor.reproduce import OBJECTS, PRECONDITIONS, SCRIPTS
from executor.reproduce import summarize as summarize_table6
from executor.sim.faults import Fault

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "domains/assembly/scenarios/paper.json"
DOMAIN = ROOT / "domains/assembly/domain.pddl"
TWO_ARMS = ROOT / "domains/assembly/problems/paper-two-arms.pddl"
ONE_ARM = ROOT / "domains/assembly/problems/paper.pddl"
TRIALS = 20
QUICK_TRIALS = 2
TARGET = 0.90

#: Per fault class, the windows a trial draws from: (first, last script step, the fault's step
#: in the window plan as (action, part or tool)).
WINDOWS: dict[Fault, tuple[tuple[int, int, tuple[str, str]], ...]] = {
    Fault.SLIP: ((1, 1, ("inserting", "bolt")), (4, 4, ("aligning", "nut")), (5, 5, ("inserting", "screw"))),
    Fault.PUSH: ((4, 5, ("aligning", "nut")), (3, 4, ("wrenching", "bolt"))),
    Fault.TOOL_DROP: ((2, 2, ("mount-tool", "hammer")), (3, 3, ("mount-tool", "wrench"))),
    Fault.OUT_OF_REACH: ((1, 1, ("inserting", "bolt")), (4, 4, ("aligning", "nut")), (5, 5, ("inserting", "screw"))),
    Fault.MISSING: ((4, 5, ("aligning", "nut")), (4, 5, ("inserting", "screw"))),
    Fault.UNDONE: ((1, 2, ("hammering", "bolt")), (4, 4, ("aligning", "nut")), (5, 5, ("inserting", "screw"))),
}
ORDER = tuple(WINDOWS)


@dataclass(frozen=True)
class Trial:
    """One faults trial: class, window, its index among the class's trials, its own seed."""

    fault: str
    window: int
    index: int
    seed: int


def trials(quick: bool, seed: int) -> list[Trial]:
    """20 trials per fault class (2 with ``quick``), each with a window and a seed drawn from ``seed``."""
    n = QUICK_TRIALS if quick else TRIALS
    out = []
    for c, fault in enumerate(ORDER):
        seeds = np.random.SeedSequence([seed, 22, c]).generate_state(n)
        for i in range(n):
            out.append(Trial(fault.value, int(seeds[i] % len(WINDOWS[fault])), i, int(seeds[i])))
    return out


def _context() -> dict[str, Any]:
    """What every trial shares (loaded once per worker process)."""
    global _CTX
    if _CTX is None:
        from domains.catalogue import load_catalogue
        from domains.skills import read_skill_script
        from executor import teaching
        from planner.load import load_task
        from robots import baxter

        cat = load_catalogue()
        domain, two = load_task(DOMAIN, TWO_ARMS)
        _, one = load_task(DOMAIN, ONE_ARM)
        _CTX = {"catalogue": cat, "script": read_skill_script(SCRIPT), "primitives": teaching.cached(cat),
                "robot": baxter.load(), "domain": domain, "two": two, "one": one}
    return _CTX


_CTX: dict[str, Any] | None = None


def _cell(seed: int, first: int) -> tuple[Any, np.random.Generator]:
    """Table 6's scene for ``seed`` with the parts in the states of the script steps before ``first``."""
    from executor.run import Executor
    from executor.sim.scene import random_setup

    c = _context()
    script = c["script"]
    rng = np.random.default_rng(seed)
    setup = random_setup(c["catalogue"], OBJECTS, rng)
    ex = Executor(c["catalogue"], setup, c["primitives"], robot=c["robot"], seed=int(rng.integers(2**31)))
    last: dict[str, int] = {}
    for k, st in enumerate(script.steps[: first - 1]):
        last[st.part] = k
    for part, k in last.items():
        st = script.steps[k]
        ex.place(part, script.base_of(st.reference), np.asarray(st.state.matrix))
    return ex, rng


def _goal(last: int) -> Any:
    """The goal of script steps 1..last (their part states)."""
    from domains.vocabulary import STATE_FOR_ACTION
    from planner.model import And, Atom

    steps = _context()["script"].steps[:last]
    atoms = dict.fromkeys((st.part, STATE_FOR_ACTION[st.action]) for st in steps)
    return And(tuple(Atom("part-state", a) for a in atoms))


def _window_task(ex: Any, problem: Any, last: int, name: str) -> tuple[Any, Any]:
    """The window's problem from what the robot sees now, and its plan (None when there is none)."""
    from executor.closed_loop import ClosedLoop
    from executor.replan import problem_for
    from planner.solve import plan

    c = _context()
    look = ClosedLoop(ex, c["domain"], problem, c["script"]).look()
    window, _ = problem_for(c["domain"], problem, [look], name=name, goal=_goal(last))
    result = plan(c["domain"], window, timeout=60.0)
    return window, result.plan


def run(trial: Trial) -> dict[str, Any]:
    """One faults trial; returns recovered, lost, replans, the audit and what happened."""
    from executor.closed_loop import ClosedLoop
    from executor.grounding import ground
    from executor.recovery import scene_reaches
    from executor.sim.faults import Injector, parse_fault

    c = _context()
    fault = Fault(trial.fault)
    first, last, (action, subject) = WINDOWS[fault][trial.window]
    ex, rng = _cell(trial.seed, first)
    base = {"fault": trial.fault, "index": trial.index, "seed": trial.seed, "window": f"{first}-{last}",
            "subject": subject}
    window, plan = _window_task(ex, c["two"], last, f"faults-{first}-{last}")
    if plan is None:
        return {**base, "recovered": False, "lost": [], "replans": 0, "detail": "no plan for the window"}
    steps = ground(plan, c["script"])
    k = next(i for i, s in enumerate(steps, start=1) if s.action == action and subject in (s.part, s.tool))
    spec = parse_fault(f"{fault.value}@{k}", steps)
    reaches = scene_reaches(c["robot"], c["catalogue"], c["primitives"], c["script"], spec.subject)
    injector = Injector(spec, steps, c["script"], int(rng.integers(2**31)), reaches, ex.setup)
    res = ClosedLoop(ex, c["domain"], window, c["script"], faults=injector).run(plan, steps)
    return {**base, **_outcome(res, fault, spec.subject)}


def _outcome(res: Any, fault: Fault | None, subject: str) -> dict[str, Any]:
    """A trial's row from a closed-loop result."""
    stop = res.stop
    if fault == Fault.MISSING:
        named = stop is not None and subject in stop.missing and any(subject in g for g in stop.unreachable)
        recovered = bool(named and stop.cause.value == "no-plan")
    else:
        recovered = bool(res.goal_true)
    times = [r.time_s["total"] for r in res.replans]
    return {
        "recovered": recovered,
        "goal_true": bool(res.goal_true),
        "goal_observed": bool(res.goal_believed),
        "lost": list(res.lost),
        "replans": len(res.replans),
        "replan_time_s": times,
        "audit_valid": bool(res.audit.valid),
        "audit": res.audit.lines(),
        "stop": None if stop is None else stop.cause.value,
        "detail": "" if stop is None else stop.detail,
        "executed": list(res.executed),
        "faults": [e.detail for e in res.events],
        "sim_time_s": round(res.report.sim_time_s, 3),
        "wall_time_s": round(res.report.wall_time_s, 3),
    }


def summarize(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Per fault class: trials, recovered rate, mean replans, lost, audit, replan times; markdown."""
    rows = []
    for fault in ORDER:
        rs = [r for r in results if r["fault"] == fault.value]
        if not rs:
            continue
        times = [t for r in rs for t in r.get("replan_time_s", [])]
        stops = Counter(r.get("stop") or "-" for r in rs if not r["recovered"])
        rows.append({
            "fault": fault.value,
            "trials": len(rs),
            "recovered_rate": round(sum(r["recovered"] for r in rs) / len(rs), 3),
            "replans": round(float(np.mean([r["replans"] for r in rs])), 2),
            "lost": sum(bool(r["lost"]) for r in rs),
            "audit_valid": sum(bool(r.get("audit_valid")) for r in rs),
            "fired": sum(bool(r.get("faults")) for r in rs),
            "replan_time_s": {"mean": round(float(np.mean(times)), 3) if times else 0.0,
                              "max": round(float(np.max(times)), 3) if times else 0.0},
            "not_recovered": dict(sorted(stops.items())),
            "mean_sim_time_s": round(float(np.mean([r.get("sim_time_s", 0.0) for r in rs])), 2),
            "target": TARGET,
        })
    lines = [
        "Recovered: the goal holds on the simulator's truth (missing: the run stops with no plan, naming the "
        "part and an unreachable goal); lost: trials ending with a believed fact the truth contradicts.",
        "",
        "| fault | trials | recovered | replans (mean) | lost | audit valid | replan s mean / max | not recovered |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        nr = ", ".join(f"{k} {v}" for k, v in r["not_recovered"].items()) or "-"
        lines.append(f"| {r['fault']} | {r['trials']} | {r['recovered_rate']:.2f} | {r['replans']:.2f} | {r['lost']} "
                     f"| {r['audit_valid']}/{r['trials']} | {r['replan_time_s']['mean']:.2f} / "
                     f"{r['replan_time_s']['max']:.2f} | {nr} |")
    return {"table": "faults", "classes": rows, "markdown": "\n".join(lines)}


def plot(summary: dict[str, Any], out_dir: Path) -> list[Path]:
    """Bar chart of the recovered rate per fault class, with the target (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = summary.get("classes", [])
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7, 3.4))
    x = np.arange(len(rows))
    ax.bar(x, [r["recovered_rate"] for r in rows], 0.55, color="#2c7fb8")
    for i, r in enumerate(rows):
        ax.text(i, r["recovered_rate"] + 0.02, f"{r['replans']:.1f} replans\nlost {r['lost']}", ha="center", fontsize=7)
    ax.axhline(TARGET, color="k", ls="--", lw=0.8, label=f"target {TARGET:.2f}")
    ax.set_xticks(x, [r["fault"] for r in rows], fontsize=8)
    ax.set_ylim(0, 1.2)
    ax.set_ylabel("recovered rate")
    ax.set_title("Faults: recovery by observing and replanning", fontsize=9)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    path = out_dir / "faults.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [path]


FAULTS = Table(name="faults", trials=trials, run=run, summarize=summarize, plot=plot)


# ---- Table 6 with replanning ---------------------------------------------------------------------


def run_table6(trial: Any) -> dict[str, Any]:
    """One Table 6 trial (executor.reproduce's seeds, scene, placements and plan) run closed loop."""
    from domains.se3 import inv_T
    from domains.state import AssemblyState
    from executor.closed_loop import ClosedLoop
    from executor.grounding import ground
    from executor.reproduce import TOOLS
    from executor.run import Executor
    from executor.sim.scene import random_setup
    from planner.plans import parse_plan

    c = _context()
    script = c["script"]
    number, action, part, ref, _ = SCRIPTS[trial.script - 1]
    rng = np.random.default_rng(trial.seed)
    setup = random_setup(c["catalogue"], OBJECTS, rng)
    ex = Executor(c["catalogue"], setup, c["primitives"], robot=c["robot"], seed=int(rng.integers(2**31)))
    for p, k in PRECONDITIONS[number]:
        ex.place(p, script.base_of(script.steps[k].reference), np.asarray(script.steps[k].state.matrix))
    tool = TOOLS.get(action)
    text = (f"(mount-tool {tool} left-gripper workstation)\n({action} {part} {ref} {tool} left-gripper)"
            if tool else f"({action} {part} {ref} left-gripper)")
    plan = parse_plan(text)
    index = next(i for i, s in enumerate(script.steps, start=1) if (s.action, s.part, s.reference) == (action, part, ref))
    look = ClosedLoop(ex, c["domain"], c["one"], script).look()
    from executor.replan import problem_for

    window, _ = problem_for(c["domain"], c["one"], [look], name=f"table6-{number}", goal=_goal(index))
    res = ClosedLoop(ex, c["domain"], window, script).run(plan, ground(plan, script))
    st = script.steps[index - 1]
    S = inv_T(ex.world.pose(script.base_of(ref))) @ ex.world.pose(part)
    err = AssemblyState.from_matrix(S).error_to(AssemblyState.from_matrix(np.asarray(st.state.matrix)),
                                                c["catalogue"].get(part).symmetry)
    attempts = sum(s.attempts for s in res.report.steps if s.action == action)
    return {"script": number, "index": trial.index, "seed": trial.seed, "success": bool(res.report.success),
            "cause": None if res.report.failure is None else res.report.failure.cause.value,
            "attempts": attempts, "error_mm": round(err[0], 3), "error_deg": round(err[1], 3),
            "sim_time_s": round(res.report.sim_time_s, 3), "replans": len(res.replans), "lost": list(res.lost),
            "audit_valid": bool(res.audit.valid)}


def summarize_table6_replan(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Table 6's summary, with the replans and lost trials per script beside it."""
    out = summarize_table6(results)
    for row in out["scripts"]:
        rs = [r for r in results if r["script"] == row["script"]]
        row["replans"] = round(float(np.mean([r.get("replans", 0) for r in rs])), 2)
        row["lost"] = sum(bool(r.get("lost")) for r in rs)
    extra = ["", "| script | replans (mean) | lost |", "|---|---|---|"]
    extra += [f"| {r['script']} | {r['replans']:.2f} | {r['lost']} |" for r in out["scripts"]]
    out["markdown"] = out["markdown"] + "\n" + "\n".join(extra)
    out["table"] = "table6-replan"
    return out


def plot_table6_replan(summary: dict[str, Any], out_dir: Path) -> list[Path]:
    """Success per script with replanning, beside the paper's (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = summary.get("scripts", [])
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    x = np.arange(len(rows))
    fig, ax = plt.subplots(figsize=(7, 3.4))
    ax.bar(x - 0.2, [r["paper"] for r in rows], 0.4, label="paper (real Baxter)", color="#999999")
    ax.bar(x + 0.2, [r["success_rate"] for r in rows], 0.4, label="ours, replanning on", color="#c0392b")
    ax.axhline(0.95, color="k", ls="--", lw=0.8, label="target 0.95")
    ax.set_xticks(x, [f"{r['script']}: {r['action']}\n{r['part']}" for r in rows], fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("success rate")
    ax.set_title("Table 6 with replanning on", fontsize=9)
    ax.legend(fontsize=7, loc="lower left")
    fig.tight_layout()
    path = out_dir / "table6-replan.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [path]


def _table6_trials(quick: bool, seed: int) -> list[Any]:
    from executor.reproduce import trials as table6_trials

    return table6_trials(quick, seed)


TABLE6_REPLAN = Table(name="table6-replan", trials=_table6_trials, run=run_table6,
                      summarize=summarize_table6_replan, plot=plot_table6_replan)
