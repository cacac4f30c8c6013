"""`pad` commands for planning: check, fmt, plan, validate, planners.

Every heavy import happens inside the command that needs it: `pad check`, `pad fmt` and
`pad validate` import only the planner's reader, checker and validator.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from pad.commands._common import (
    EXIT_BAD_INPUT,
    EXIT_NEGATIVE,
    JsonOpt,
    SeedOpt,
    check_number,
    check_output_file,
    emit_json,
    error_json,
    guard,
    info,
    stderr,
    stdout,
    wrote,
)


def _diagnostic_json(e: object) -> dict[str, object]:
    return {"file": getattr(e, "file", None), "line": getattr(e, "line", None), "col": getattr(e, "column", None),
            "message": getattr(e, "detail", str(e)), "severity": getattr(e, "severity", "error")}


@guard
def check_cmd(
    domain: Path = typer.Argument(..., help="Domain file."),
    problem: Path | None = typer.Argument(None, help="Problem file."),
    strict: bool = typer.Option(False, "--strict", help="Warnings are errors (exit 2, at the same positions)."),
    scene: Path | None = typer.Option(
        None, "--scene", help="The robot's scene (pad.scene/1, or a folder with scene.json such as pad learn's "
        "output): warn where a reach fact contradicts the geometry."),
    scripts: Path | None = typer.Option(
        None, "--scripts", help="Skill scripts of the problem, with --scene (default: scripts.json beside the scene)."),
    out: Path | None = typer.Option(None, "-o", "--out", help="Write the JSON report here."),
    json_out: bool = JsonOpt,
    seed: int = SeedOpt,
) -> None:
    """Parse and lint: one file:line:col: error|warning: message line per problem found.

    Sloppy PDDL that VAL and Fast Downward accept (a missing requirement flag, a type under two
    parents, a repeated name in a predicate declaration, no space before a ?variable) is a
    warning (exit 0); --strict makes it an error.
    """
    import json

    from domains.files import write_atomic
    from planner.load import diagnose

    check_output_file("--out", out)
    _, prob, found = diagnose(domain, problem, strict=strict)
    found += _geometry_warnings(problem, prob, scene, scripts, seed, found)
    errors = [e for e in found if e.severity == "error"]
    warnings = [e for e in found if e.severity == "warning"]
    report: dict[str, Any] = {"ok": not errors, "errors": [_diagnostic_json(e) for e in errors],
                              "warnings": [_diagnostic_json(e) for e in warnings]}
    if errors:  # the error fields every command's --json error has, for the first error
        report.update({k: v for k, v in error_json(errors[0], EXIT_BAD_INPUT).items() if k != "errors"})
    if out is not None:
        write_atomic(out, json.dumps(report, indent=2) + "\n")
        wrote("report", out)
    if json_out:
        emit_json(report)
    for e in found:
        stderr.print(str(e), markup=False)
    if errors:
        raise typer.Exit(EXIT_BAD_INPUT)
    if not json_out:
        tail = f" ({len(warnings)} warning{'s' if len(warnings) != 1 else ''})" if warnings else ""
        info(f"ok: {domain}" + (f" {problem}" if problem else "") + tail)


def _geometry_warnings(problem_file: Path | None, problem: object, scene: Path | None, scripts: Path | None,
                       seed: int, found: list[Any]) -> list[Any]:
    """With --scene, the reach facts the robot's geometry contradicts (pad.commands.reach)."""
    if scene is None:
        return []
    if problem_file is None or problem is None:
        from domains.errors import InputError

        if problem_file is None:
            raise InputError("--scene needs a problem file")
        return []
    if any(e.severity == "error" for e in found):
        return []
    from pad.commands.reach import reach_warnings

    return reach_warnings(problem_file, problem, scene, scripts, seed)


@guard
def fmt_cmd(
    file: Path = typer.Argument(..., help="PDDL file to format."),
    write: bool = typer.Option(False, "--write", help="Rewrite the file in place (atomically)."),
    check_only: bool = typer.Option(False, "--check", help="Exit 1 when the file is not canonical."),
    out: Path | None = typer.Option(None, "-o", "--out", help="Write the formatted text here."),
    json_out: bool = JsonOpt,
    seed: int = SeedOpt,
) -> None:
    """Canonical formatting (comments kept); --write rewrites atomically, --check exits 1 if not canonical."""
    from domains.errors import InputError
    from domains.files import write_atomic
    from planner.fmt import format_source
    from planner.reader import raise_errors, read_source
    from planner.sexpr import parse_file

    if write and check_only:
        raise InputError("--write and --check exclude each other")
    check_output_file("--out", out)
    source = parse_file(file)
    _, errors = read_source(source)
    raise_errors(errors)  # only text that reads as PDDL is rewritten
    text = format_source(source)
    original = file.read_text(encoding="utf-8")
    canonical = text == original
    if json_out:
        emit_json({"file": str(file), "canonical": canonical, "written": bool(write and not canonical)})
    if check_only:
        if not canonical:
            stderr.print(f"{file}: not in canonical form (run: pad fmt --write {file})", markup=False)
            raise typer.Exit(EXIT_NEGATIVE)
        return
    if write:
        if not canonical:
            write_atomic(file, text)
            wrote("formatted", file)
        return
    if out is not None:
        write_atomic(out, text)
        wrote("formatted", out)
    elif not json_out:
        typer.echo(text, nl=False)


@guard
def plan_cmd(
    domain: Path = typer.Argument(..., help="Domain file."),
    problem: Path = typer.Argument(..., help="Problem file."),
    planner: str = typer.Option("fast-downward", "--planner", help="Engine (see `pad planners`)."),
    timeout: float = typer.Option(60.0, "--timeout", help="Seconds before giving up (status timeout, exit 3)."),
    out: Path | None = typer.Option(None, "-o", "--out", help="Write the plan (IPC format) here."),
    optimise: bool = typer.Option(True, "--optimise/--no-optimise",
                                  help="Try to satisfy violated preferences (greedy, within --timeout)."),
    optimal: bool = typer.Option(False, "--optimal",
                                 help="After the first plan, search an optimal one (A* with LM-cut) on the time left."),
    anytime: bool = typer.Option(False, "--anytime",
                                 help="Keep improving the plan until --timeout (Fast Downward's LAMA); the last one wins."),
    json_out: bool = JsonOpt,
    seed: int = SeedOpt,
) -> None:
    """Solve; prints the plan, one (action arg ...) per line, then ; cost = N.

    The first valid plan found is returned at once (--optimal and --anytime ask for better
    ones). Problems with preferences then make violated preferences hard one at a time,
    heaviest first, keeping every improvement (--no-optimise skips that).
    """
    from domains.errors import InputError
    from planner import early
    from planner.engines import FastDownward, get_engine
    from planner.status import Search

    check_number("--timeout", timeout, positive=True)
    if optimal and anytime:
        raise InputError("--optimal and --anytime exclude each other")
    check_output_file("--out", out)
    engine = get_engine(planner)  # an unknown planner is bad usage, said before any work
    mode = Search.OPTIMAL if optimal else Search.ANYTIME if anytime else Search.FIRST
    # --timeout bounds the whole command, start-up included; a start-up that used it all still
    # leaves the engine a moment, never more than the user asked for
    timeout = max(min(timeout, 0.1), timeout - _since_start())
    # Fast Downward starts on the files as written while PAD reads them (used if nothing needs compiling)
    speculation = None
    if isinstance(engine, FastDownward) and mode is Search.FIRST and engine.installed():
        speculation = early.claim(domain, problem, timeout) or engine.speculate(domain, problem, timeout)
    else:
        early.cancel()  # started from the command line's words, not wanted by these options
    try:
        from domains.files import write_atomic
        from planner.load import load_task
        from planner.plans import format_plan
        from planner.solve import plan

        d, p = load_task(domain, problem)
        result = plan(d, p, planner=planner, timeout=timeout, optimise=optimise, domain_file=str(domain),
                      problem_file=str(problem), mode=mode, speculation=speculation, checked=True)
    finally:
        if speculation is not None:
            speculation.cancel()
    text = format_plan(result.plan) if result.plan is not None else ""
    if out is not None and result.plan is not None:
        write_atomic(out, text)
        wrote("plan", out)
    if json_out:
        emit_json(result.to_json())
    elif result.plan is not None:
        stdout.print(text, end="", markup=False)
        if result.validation and result.validation.violated:
            info("violated preferences: " + ", ".join(result.validation.violated))
    else:
        stderr.print(f"{result.status}: no plan found by {planner} ({result.time_s:.1f} s); "
                     f"why: pad explain {domain} {problem}", markup=False)
    raise typer.Exit(result.status.exit_code)


def _since_start() -> float:
    """Seconds since this process started when it is the ``pad`` command (0 when PAD runs inside
    another program, such as a test runner, or where /proc does not say)."""
    import os
    import sys
    import time

    from planner.early import is_pad_command

    if not (sys.argv and is_pad_command(sys.argv[0])):
        return 0.0
    try:
        with open("/proc/self/stat", encoding="ascii") as fh:  # noqa: PTH123
            started = int(fh.read().rsplit(")", 1)[1].split()[19]) / os.sysconf("SC_CLK_TCK")
        return max(0.0, time.clock_gettime(time.CLOCK_BOOTTIME) - started)
    except (OSError, ValueError, IndexError, AttributeError):
        return 0.0


@guard
def validate_cmd(
    domain: Path = typer.Argument(..., help="Domain file."),
    problem: Path = typer.Argument(..., help="Problem file."),
    plan_file: Path = typer.Argument(..., metavar="PLAN", help="Plan file (IPC format)."),
    out: Path | None = typer.Option(None, "-o", "--out", help="Write the JSON report here."),
    json_out: bool = JsonOpt,
    seed: int = SeedOpt,
) -> None:
    """Check a plan: preconditions, goal, trajectory constraints, preference violations.

    Exit 1 when a well-formed plan breaks a precondition, a constraint or the goal; exit 2 when
    a step is no instance of a domain action (unknown action or object, wrong arity or type).
    """
    import json

    from domains.files import write_atomic
    from planner.load import load_task
    from planner.plans import read_plan
    from planner.reader import raise_errors
    from planner.validate import describe_failure, malformed_steps, validate

    check_output_file("--out", out)
    d, p = load_task(domain, problem)
    steps = read_plan(plan_file)
    raise_errors(malformed_steps(d, p, steps, file=str(plan_file)))
    result = validate(d, p, steps)
    if out is not None:
        write_atomic(out, json.dumps(result.to_json(), indent=2) + "\n")
        wrote("report", out)
    if json_out:
        emit_json(result.to_json())
    elif result.valid:
        metric = "" if result.metric is None else f", metric {result.metric:g}"
        violated = f"; violated preferences: {', '.join(result.violated)}" if result.violated else ""
        stdout.print(f"valid plan ({result.length} steps{metric}){violated}", markup=False)
    else:
        assert result.failure is not None
        stdout.print(f"invalid plan: {describe_failure(result.failure, result.length)}", markup=False)
    raise typer.Exit(0 if result.valid else EXIT_NEGATIVE)


@guard
def planners_cmd(
    out: Path | None = typer.Option(None, "-o", "--out", help="Write the JSON list here."),
    json_out: bool = JsonOpt,
    seed: int = SeedOpt,
) -> None:
    """The registry: each engine, whether it is installed, what PDDL features it takes."""
    import json

    from domains.files import write_atomic
    from planner.engines import engine_names, get_engine

    check_output_file("--out", out)
    rows = []
    for name in engine_names():
        engine = get_engine(name)
        rows.append({"name": name, "installed": engine.installed(), "features": list(engine.features),
                     "install": engine.install_hint})
    if out is not None:
        write_atomic(out, json.dumps(rows, indent=2) + "\n")
        wrote("engine list", out)
    if json_out:
        emit_json(rows)
        return
    for r in rows:
        mark = "installed" if r["installed"] else f"missing ({r['install']})"
        stdout.print(f"{r['name']:<22} {mark:<12} {' '.join(r['features'])}", markup=False)  # type: ignore[arg-type]


def register(app: typer.Typer) -> None:
    """Add this area's commands to `app`."""
    app.command("check")(check_cmd)
    app.command("fmt")(fmt_cmd)
    app.command("plan")(plan_cmd)
    app.command("validate")(validate_cmd)
    app.command("planners")(planners_cmd)
