"""Run one unified-planning OneshotPlanner on PDDL files in its own process (hard time-out).

``python -m planner.up_runner ENGINE DOMAIN PROBLEM TIMEOUT`` prints one JSON object:
``{"status": "solved"|"timeout"|"unsolvable"|"error", "steps": [[name, [args]]], "message"}``.
"""

from __future__ import annotations

import json
import sys
import time

STARTED = time.perf_counter()


def main(argv: list[str]) -> int:
    """Entry point; returns the process exit code (0 whatever the planning outcome).

    TIMEOUT counts from this process's start: importing unified-planning and reading the task
    come out of the engine's time.
    """
    engine, domain, problem, timeout = argv[0], argv[1], argv[2], float(argv[3])
    from unified_planning.engines import PlanGenerationResultStatus as S
    from unified_planning.io import PDDLReader
    from unified_planning.shortcuts import OneshotPlanner, get_environment

    get_environment().credits_stream = None
    out: dict[str, object]
    try:
        up_problem = PDDLReader().parse_problem(domain, problem)
        left = timeout - (time.perf_counter() - STARTED)
        if left <= 0:
            sys.stdout.write(json.dumps({"status": "timeout", "steps": []}) + "\n")
            return 0
        with OneshotPlanner(name=engine) as planner:
            res = planner.solve(up_problem, timeout=left)
    except Exception as err:  # report, the caller maps it to EngineError
        out = {"status": "error", "steps": [], "message": f"{type(err).__name__}: {str(err).splitlines()[0]}"}
    else:
        if res.status in (S.SOLVED_SATISFICING, S.SOLVED_OPTIMALLY) and res.plan is not None:
            steps = [[ai.action.name.lower(), [str(p).lower() for p in ai.actual_parameters]]
                     for ai in res.plan.actions]
            out = {"status": "solved", "steps": steps}
        elif res.status == S.TIMEOUT:
            out = {"status": "timeout", "steps": []}
        elif res.status in (S.UNSOLVABLE_PROVEN, S.UNSOLVABLE_INCOMPLETELY):
            out = {"status": "unsolvable", "steps": []}
        else:
            out = {"status": "error", "steps": [], "message": res.status.name}
    sys.stdout.write(json.dumps(out) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
