"""Run one unified-planning OneshotPlanner on PDDL files in its own process (hard time-out).

``python -m planner.up_runner [--constraints] ENGINE DOMAIN PROBLEM TIMEOUT`` prints one JSON
object: ``{"status": "solved"|"timeout"|"unsolvable"|"error", "steps": [[name, [args]]],
"message"}``. With ``--constraints`` the task's trajectory constraints are first compiled away by
unified-planning's TrajectoryConstraintsRemover and the plan is mapped back to the task's
actions. TIMEOUT counts from this process's start: importing unified-planning, reading the task
and compiling it come out of the engine's time, and the parent kills the process soon after.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from typing import Any

STARTED = time.perf_counter()
_ENGINES: list[Any] = []  # the running OneshotPlanner: its planner process is ended with this one


def _stop(signum: int, frame: object) -> None:
    """On SIGTERM, end the planner process unified-planning started (in a session of its own,
    out of reach of the parent's kill) before exiting."""
    for engine in _ENGINES:
        proc = getattr(engine, "_process", None)
        if proc is not None:
            try:
                os.killpg(os.getpgid(proc.pid), signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
    os._exit(0)


def _first_line(err: Exception) -> str:
    text = str(err).strip()
    return f"{type(err).__name__}: {text.splitlines()[0]}" if text else type(err).__name__


def _solve(engine: str, domain: str, problem: str, timeout: float, constraints: bool) -> dict[str, Any]:
    from unified_planning.engines import PlanGenerationResultStatus as S
    from unified_planning.io import PDDLReader
    from unified_planning.shortcuts import OneshotPlanner, get_environment

    get_environment().credits_stream = None
    try:
        up_problem = PDDLReader().parse_problem(domain, problem)
    except Exception as err:  # noqa: BLE001 - UP's reader raises many types: reported to the caller
        return {"status": "error", "stage": "read", "steps": [], "message": _first_line(err)}
    back = None
    if constraints:
        from unified_planning.engines import CompilationKind
        from unified_planning.engines.compilers.trajectory_constraints_remover import (
            TrajectoryConstraintsRemover,
        )

        try:
            # not in UP's default factory table: the compiler is instantiated directly
            compiled = TrajectoryConstraintsRemover().compile(up_problem,
                                                              CompilationKind.TRAJECTORY_CONSTRAINTS_REMOVING)
        except Exception as err:  # noqa: BLE001
            return {"status": "error", "stage": "compile", "steps": [], "message": _first_line(err)}
        up_problem, back = compiled.problem, compiled.map_back_action_instance
    left = timeout - (time.perf_counter() - STARTED)
    if left <= 0:
        return {"status": "timeout", "steps": []}
    try:
        kind = {"problem_kind": up_problem.kind} if constraints else {}
        with OneshotPlanner(name=engine, **kind) as planner:
            _ENGINES.append(planner)
            res = planner.solve(up_problem, timeout=left)
    except Exception as err:  # noqa: BLE001
        return {"status": "error", "stage": "solve", "steps": [], "message": _first_line(err)}
    if res.status in (S.SOLVED_SATISFICING, S.SOLVED_OPTIMALLY) and res.plan is not None:
        found = res.plan.replace_action_instances(back) if back is not None else res.plan
        steps = [[ai.action.name.lower(), [str(p).lower() for p in ai.actual_parameters]] for ai in found.actions]
        return {"status": "solved", "steps": steps}
    if res.status == S.TIMEOUT:
        return {"status": "timeout", "steps": []}
    if res.status in (S.UNSOLVABLE_PROVEN, S.UNSOLVABLE_INCOMPLETELY):
        return {"status": "unsolvable", "steps": []}
    return {"status": "error", "stage": "solve", "steps": [], "message": res.status.name}


def main(argv: list[str]) -> int:
    """Entry point; returns the process exit code (0 whatever the planning outcome)."""
    signal.signal(signal.SIGTERM, _stop)
    constraints = bool(argv) and argv[0] == "--constraints"
    engine, domain, problem, timeout = argv[int(constraints):int(constraints) + 4]
    out = _solve(engine, domain, problem, float(timeout), constraints)
    sys.stdout.write(json.dumps(out) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
