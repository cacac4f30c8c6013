"""Planning benchmark: generated assembly problems of growing size, PAD vs the plain UP baseline.

Per size: `pad plan` wall time (the CLI in a subprocess, Fast Downward through PAD's monitor
compilation), the baseline (unified-planning PDDLReader + TrajectoryConstraintsRemover + Fast
Downward via OneshotPlanner, in this process), `pad plan --planner pyperplan`, and plan lengths.

    .venv/bin/python benchmarks/planning.py                 # 5 .. 320 parts
    .venv/bin/python benchmarks/planning.py --sizes 5 10    # smoke run
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

DOMAIN = REPO / "domains" / "assembly" / "domain.pddl"
TOOL_ACTIONS = {  # action -> (state it produces, tool, ability)
    "hammering": ("hammered-in", "hammer", "can-hammer"),
    "wrenching": ("wrenched-to-angle", "wrench", "can-wrench"),
    "screwing": ("screwed-in", "screwdriver", "can-screw"),
    "sawing": ("sawn", "saw", "can-saw"),
    "drilling": ("drilled", "drill", "can-drill"),
    "rasping": ("rasped", "wood-planer", "can-rasp"),
    "fixing": ("fixed", "g-clamp", "can-fix"),
}
NO_TOOL = {"aligning": ("aligned", "can-align")}


def generate(n_parts: int, seed: int = 0) -> str:
    """An assembly problem: n parts on a baseboard, 2-4 actions each, tools put back at the end.

    Demonstrated order: each part's actions in sequence, and each part's first action after the
    previous part's last one, all as ``sometime-before`` between consecutive part states.
    """
    rng = np.random.default_rng(seed)
    parts = [f"part{i}" for i in range(n_parts)]
    steps: list[list[str]] = []
    for _ in parts:
        k = int(rng.integers(1, 4))  # 1-3 more actions after inserting: 2-4 per part
        extra = list(rng.choice(sorted(TOOL_ACTIONS) + sorted(NO_TOOL), size=k, replace=False))
        steps.append(["inserting", *extra])
    tools = sorted({TOOL_ACTIONS[a][1] for s in steps for a in s if a in TOOL_ACTIONS})
    state = {"inserting": "inserted", **{a: v[0] for a, v in TOOL_ACTIONS.items()}, "aligning": "aligned"}
    abilities = ["can-insert", "can-align", *sorted({v[2] for v in TOOL_ACTIONS.values()})]
    init = ["(part-ready baseboard)", "(part-at baseboard workstation)", "(gripper-can-reach left-gripper baseboard)"]
    init += [f"(gripper-able left-gripper {a})" for a in abilities]
    for t in tools:
        init.append(f"(tool-at {t} workstation)")
        init += [f"(tool-for {t} {v[2]})" for v in TOOL_ACTIONS.values() if v[1] == t]
    for p in parts:
        init += [f"(part-at {p} workstation)", f"(gripper-can-reach left-gripper {p})", f"(mates {p} baseboard)"]
    goal = [f"(part-state {p} {state[a]})" for p, s in zip(parts, steps, strict=True) for a in s]
    goal += [f"(tool-at {t} workstation)" for t in tools]
    sequence = [f"(part-state {p} {state[a]})" for p, s in zip(parts, steps, strict=True) for a in s]
    constraints = [f"(sometime-before {b} {a})" for a, b in zip(sequence, sequence[1:], strict=False)]
    objects = ["left-gripper - gripper", "workstation - station", "baseboard - part"]
    objects += [" ".join(parts) + " - part"] if parts else []
    objects += [" ".join(tools) + " - tool"] if tools else []
    nl = "\n    "
    return (
        f"(define (problem assembly-{n_parts})\n  (:domain assembly)\n  (:objects{nl}{nl.join(objects)})\n"
        f"  (:init{nl}{nl.join(init)})\n  (:goal (and{nl}{nl.join(goal)}))\n"
        f"  (:constraints (and{nl}{nl.join(constraints)})))\n"
    )


def _cpu() -> float:
    """CPU seconds of this process and its finished children (wall time is shared with others)."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


Result = tuple[str, float, float, int | None]  # status, wall s, CPU s, plan length


def run_pad(problem: Path, planner: str, timeout: float) -> Result:
    """`pad plan --json` in a subprocess (CLI start-up included)."""
    cmd = [str(REPO / ".venv/bin/pad"), "plan", str(DOMAIN), str(problem), "--planner", planner,
           "--timeout", str(timeout), "--json"]
    t0, c0 = time.perf_counter(), _cpu()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout + 60)
    wall, cpu = time.perf_counter() - t0, _cpu() - c0
    try:
        obj = json.loads(proc.stdout)
    except json.JSONDecodeError:
        return f"error: {proc.stderr.strip()[:80]}", wall, cpu, None
    return obj["status"], wall, cpu, (len(obj["plan"]) if obj["status"] == "solved" else None)


def run_pad_inprocess(problem: Path, timeout: float) -> Result:
    """planner.solve.plan in this process: the same footing as the baseline."""
    from planner.load import load_task
    from planner.solve import plan

    t0, c0 = time.perf_counter(), _cpu()
    d, p = load_task(DOMAIN, problem)
    res = plan(d, p, planner="fast-downward", timeout=timeout)
    wall, cpu = time.perf_counter() - t0, _cpu() - c0
    return res.status, wall, cpu, (len(res.plan.steps) if res.plan else None)


def run_baseline(problem: Path, timeout: float) -> Result:
    """The baseline in a child process (its own session), killed with its planner at ``timeout``."""
    import multiprocessing as mp
    import os
    import signal

    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    t0, c0 = time.perf_counter(), _cpu()

    def child() -> None:
        os.setsid()
        queue.put(_baseline(problem, timeout))

    proc = ctx.Process(target=child)
    proc.start()
    proc.join(timeout + 5)
    if proc.is_alive():
        assert proc.pid is not None
        os.killpg(proc.pid, signal.SIGKILL)
        proc.join()
        return "timeout", time.perf_counter() - t0, _cpu() - c0, None
    status, wall, cpu, length = queue.get()
    return status, wall, cpu, length


def _baseline(problem: Path, timeout: float) -> Result:
    """unified-planning PDDLReader + TrajectoryConstraintsRemover + OneshotPlanner(fast-downward)."""
    from unified_planning.engines import CompilationKind, PlanGenerationResultStatus
    from unified_planning.engines.compilers.trajectory_constraints_remover import (
        TrajectoryConstraintsRemover,
    )
    from unified_planning.io import PDDLReader
    from unified_planning.shortcuts import OneshotPlanner, get_environment

    get_environment().credits_stream = None
    t0, c0 = time.perf_counter(), _cpu()
    up_problem = PDDLReader().parse_problem(str(DOMAIN), str(problem))
    compiled = TrajectoryConstraintsRemover().compile(up_problem, CompilationKind.TRAJECTORY_CONSTRAINTS_REMOVING)
    with OneshotPlanner(name="fast-downward") as planner:
        res = planner.solve(compiled.problem, timeout=max(1.0, timeout - (time.perf_counter() - t0)))
    wall, cpu = time.perf_counter() - t0, _cpu() - c0
    solved = res.status in (PlanGenerationResultStatus.SOLVED_SATISFICING, PlanGenerationResultStatus.SOLVED_OPTIMALLY)
    if solved and res.plan is not None:
        return "solved", wall, cpu, len(res.plan.actions)
    return ("timeout" if wall >= timeout - 1 or res.status == PlanGenerationResultStatus.TIMEOUT
            else res.status.name.lower()), wall, cpu, None


def ablation(n_parts: int, seed: int, timeout: float, with_tcr: bool = True) -> str:
    """Which part of PAD's pipeline buys what, on one size: a markdown table of variants."""
    from planner.compile import compile_constraints, strip_preferences
    from planner.engines import FastDownward
    from planner.joins import compile_static_joins
    from planner.load import load_task
    from planner.writer import write_domain, write_problem

    rows: list[tuple[str, Result]] = []
    with tempfile.TemporaryDirectory(prefix="pad-ablation-") as tmp:
        problem = Path(tmp) / "p.pddl"
        problem.write_text(generate(n_parts, seed))
        d, p = load_task(DOMAIN, problem)
        lama = ["--alias", "lama-first"]

        def run(name: str, joins: bool, search: list[str]) -> None:
            t0, c0 = time.perf_counter(), _cpu()
            c = compile_constraints(*strip_preferences(d, p))
            cd, cp = compile_static_joins(c.domain, c.problem) if joins else (c.domain, c.problem)
            engine = FastDownward()
            engine.search = search
            raw = engine.solve(write_domain(cd), write_problem(cp), timeout)
            rows.append((name, (raw.status, time.perf_counter() - t0, _cpu() - c0, len(raw.steps) or None)))

        run("PAD: monitors + static joins + lazy greedy FF", True, FastDownward.search)
        run("PAD without static joins", False, FastDownward.search)
        run("PAD with lama-first", True, lama)

        def tcr(name: str, search: list[str]) -> None:
            from unified_planning.engines import CompilationKind
            from unified_planning.engines.compilers.trajectory_constraints_remover import (
                TrajectoryConstraintsRemover,
            )
            from unified_planning.io import PDDLReader, PDDLWriter

            t0, c0 = time.perf_counter(), _cpu()
            up_problem = PDDLReader().parse_problem(str(DOMAIN), str(problem))
            compiled = TrajectoryConstraintsRemover().compile(up_problem,
                                                              CompilationKind.TRAJECTORY_CONSTRAINTS_REMOVING)
            writer = PDDLWriter(compiled.problem)
            engine = FastDownward()
            engine.search = search
            raw = engine.solve(writer.get_domain(), writer.get_problem(), timeout)
            rows.append((name, (raw.status, time.perf_counter() - t0, _cpu() - c0, len(raw.steps) or None)))

        if with_tcr:
            tcr("UP TrajectoryConstraintsRemover + lazy greedy FF", FastDownward.search)
            tcr("UP TrajectoryConstraintsRemover + lama-first", lama)
    lines = [f"ablation, {n_parts} parts (wall / CPU s)", "| variant | time | plan length |", "|---|---|---|"]
    for name, res in rows:
        t, length = _cell(res)
        lines.append(f"| {name} | {t} | {length} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the sizes and print one markdown table (and optionally JSON)."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[5, 10, 20, 40, 80, 160, 320])
    ap.add_argument("--timeout", type=float, default=120.0, help="seconds per planner run")
    ap.add_argument("--pyperplan-timeout", type=float, default=60.0)
    ap.add_argument("--no-baseline", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", type=Path, help="also write the rows here")
    ap.add_argument("--ablation", type=int, metavar="PARTS", help="only the ablation table at this size")
    args = ap.parse_args(argv)
    if args.ablation:
        print(ablation(args.ablation, args.seed, args.timeout, with_tcr=not args.no_baseline))
        return 0
    from rich.console import Console
    from rich.progress import Progress

    console = Console(stderr=True)
    rows = []
    skip_pyperplan = skip_baseline = False
    with tempfile.TemporaryDirectory(prefix="pad-bench-") as tmp, Progress(console=console) as progress:
        task = progress.add_task("sizes", total=len(args.sizes))
        for n in args.sizes:
            problem = Path(tmp) / f"assembly-{n}.pddl"
            problem.write_text(generate(n, args.seed))
            row: dict[str, object] = {"parts": n, "constraints": problem.read_text().count("sometime-before")}
            row["pad"] = run_pad(problem, "fast-downward", args.timeout)
            row["pad_inprocess"] = run_pad_inprocess(problem, args.timeout)
            if args.no_baseline or skip_baseline:
                row["baseline"] = ("skipped", None, None, None)
            else:
                row["baseline"] = run_baseline(problem, args.timeout)
                skip_baseline = row["baseline"][0] != "solved"  # type: ignore[index]
            if skip_pyperplan:
                row["pyperplan"] = ("skipped", None, None, None)
            else:
                row["pyperplan"] = run_pad(problem, "pyperplan", args.pyperplan_timeout)
                skip_pyperplan = row["pyperplan"][0] != "solved"  # type: ignore[index]
            rows.append(row)
            progress.advance(task)
    print(table(rows))
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


def _cell(result: object) -> tuple[str, str]:
    status, wall, cpu, length = result  # type: ignore[misc]
    if status == "solved":
        return f"{wall:.2f} / {cpu:.2f}", str(length)
    return (f"{status}" + (f" ({wall:.0f} s)" if wall is not None else "")), "-"


def table(rows: list[dict[str, object]]) -> str:
    """The results as a markdown table (times: wall / CPU seconds)."""
    head = ("| parts | orderings | `pad plan` CLI | PAD in-process | baseline UP+TCR+FD | pyperplan (`pad plan`) "
            "| plan length pad / baseline / pyperplan |")
    lines = [head, "|" + "---|" * 7]
    for r in rows:
        p, pl = _cell(r["pad"])
        q, _ = _cell(r["pad_inprocess"])
        b, bl = _cell(r["baseline"])
        y, yl = _cell(r["pyperplan"])
        lines.append(f"| {r['parts']} | {r['constraints']} | {p} | {q} | {b} | {y} | {pl} / {bl} / {yl} |")
    return "\n".join(lines) + "\n\ntimes: wall / CPU seconds (CPU includes child processes)"


if __name__ == "__main__":
    raise SystemExit(main())
