"""Unified-planning OneshotPlanners on PDDL files, in a process of their own (hard time-out).

``python -m planner.up_runner ENGINE`` imports unified-planning once and prints one JSON line,
``{"installed": bool, "features": [PDDL requirements]}`` (the engine's declared ProblemKind),
then answers requests read from stdin until it closes: each request a JSON line
``{"domain": PATH, "problem": PATH, "timeout": S, "constraints": BOOL}``, each answer a JSON
line ``{"status": "solved"|"timeout"|"unsolvable"|"error", "steps": [[name, [args]]],
"stage", "message"}``. With ``constraints`` the task's trajectory constraints are first
compiled away by unified-planning's TrajectoryConstraintsRemover and the plan is mapped back to
the task's actions. A request's time-out counts from its arrival: reading and compiling the
task come out of the engine's time, and the parent ends the process soon after.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from typing import Any

_ENGINES: list[Any] = []  # the running OneshotPlanner: its planner process is ended with this one

#: unified-planning ProblemKind features -> the PDDL requirement each one means
UP_KINDS = {
    "NEGATIVE_CONDITIONS": ":negative-preconditions",
    "DISJUNCTIVE_CONDITIONS": ":disjunctive-preconditions",
    "EQUALITIES": ":equality",
    "EXISTENTIAL_CONDITIONS": ":existential-preconditions",
    "UNIVERSAL_CONDITIONS": ":universal-preconditions",
    "CONDITIONAL_EFFECTS": ":conditional-effects",
    "ACTIONS_COST": ":action-costs",
}


def engine_info(engine: str) -> dict[str, Any]:
    """Whether unified-planning has ``engine`` as a OneshotPlanner, and the requirements it declares."""
    try:
        from unified_planning.shortcuts import get_environment

        factory = get_environment().factory
        cls = factory.engine(engine) if engine in factory.engines else None
        installed = cls is not None and bool(cls.is_oneshot_planner())
    except Exception:  # noqa: BLE001 - an engine whose import fails is not installed
        return {"installed": False, "features": []}
    try:
        declared = {str(f) for f in cls.supported_kind().features}  # type: ignore[union-attr]
    except Exception:  # noqa: BLE001 - an engine that cannot say takes plain STRIPS
        declared = set()
    return {"installed": installed,
            "features": [":strips", ":typing", *(req for flag, req in UP_KINDS.items() if flag in declared)]}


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


def _solve(engine: str, domain: str, problem: str, timeout: float, constraints: bool,
           started: float) -> dict[str, Any]:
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
            if str(err).startswith("PROBLEM NOT SOLVABLE"):  # the remover's proof: a constraint fails initially
                return {"status": "unsolvable", "steps": []}
            return {"status": "error", "stage": "compile", "steps": [], "message": _first_line(err)}
        up_problem, back = compiled.problem, compiled.map_back_action_instance
    left = timeout - (time.perf_counter() - started)
    if left <= 0:
        return {"status": "timeout", "steps": []}
    try:
        kind = {"problem_kind": up_problem.kind} if constraints else {}
        with OneshotPlanner(name=engine, **kind) as planner:
            _ENGINES.append(planner)
            res = planner.solve(up_problem, timeout=left)
            _ENGINES.remove(planner)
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


def _send(obj: dict[str, Any]) -> None:
    sys.stdout.write(json.dumps(obj) + "\n")
    sys.stdout.flush()


def main(argv: list[str]) -> int:
    """Entry point; returns the process exit code (0 whatever the planning outcomes)."""
    signal.signal(signal.SIGTERM, _stop)
    engine = argv[0]
    info = engine_info(engine)
    _send(info)
    if not info["installed"]:
        return 0
    for line in sys.stdin:
        started = time.perf_counter()
        req = json.loads(line)
        _send(_solve(engine, req["domain"], req["problem"], float(req["timeout"]), bool(req.get("constraints")),
                     started))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
