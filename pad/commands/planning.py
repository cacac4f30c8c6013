"""`pad` commands for planning: check, fmt, plan, validate, planners."""

from __future__ import annotations

from pathlib import Path

import typer

from pad.commands._common import (
    EXIT_BAD_INPUT,
    EXIT_ENGINE,
    EXIT_NEGATIVE,
    JsonOpt,
    SeedOpt,
    emit_json,
    guard,
    info,
    stderr,
    stdout,
)

_STATUS_EXIT = {"solved": 0, "unsolvable": EXIT_NEGATIVE, "timeout": EXIT_ENGINE}


def _error_json(e: object) -> dict[str, object]:
    return {"file": getattr(e, "file", None), "line": getattr(e, "line", None), "column": getattr(e, "column", None),
            "message": getattr(e, "detail", str(e))}


@guard
def check_cmd(
    domain: Path = typer.Argument(..., help="Domain file."),
    problem: Path | None = typer.Argument(None, help="Problem file."),
    out: Path | None = typer.Option(None, "-o", "--out", help="Write the JSON report here."),
    json_out: bool = JsonOpt,
    seed: int = SeedOpt,
) -> None:
    """Parse and lint; prints file:line:col: error: message per problem found."""
    import json

    from domains.files import write_atomic
    from planner.load import diagnose

    _, _, errors = diagnose(domain, problem)
    report = {"ok": not errors, "errors": [_error_json(e) for e in errors]}
    if out is not None:
        write_atomic(out, json.dumps(report, indent=2) + "\n")
    if json_out:
        emit_json(report)
    for e in errors:
        stderr.print(str(e), markup=False)
    if errors:
        raise typer.Exit(EXIT_BAD_INPUT)
    if not json_out:
        info(f"ok: {domain}" + (f" {problem}" if problem else ""))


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
        return
    if out is not None:
        write_atomic(out, text)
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
    json_out: bool = JsonOpt,
    seed: int = SeedOpt,
) -> None:
    """Solve; prints the plan, one (action arg ...) per line, then ; cost = N."""
    from domains.errors import InputError
    from domains.files import write_atomic
    from planner.load import load_task
    from planner.plans import format_plan
    from planner.solve import plan

    if timeout <= 0:
        raise InputError(f"--timeout must be positive, got {timeout}")
    d, p = load_task(domain, problem)
    result = plan(d, p, planner=planner, timeout=timeout, optimise=optimise, domain_file=str(domain),
                  problem_file=str(problem))
    text = format_plan(result.plan) if result.plan is not None else ""
    if out is not None and result.plan is not None:
        write_atomic(out, text)
    if json_out:
        emit_json(result.to_json())
    elif result.plan is not None:
        stdout.print(text, end="", markup=False)
        if result.validation and result.validation.violated:
            info("violated preferences: " + ", ".join(result.validation.violated))
    else:
        stderr.print(f"{result.status}: no plan found by {planner} ({result.time_s:.1f} s)", markup=False)
    raise typer.Exit(_STATUS_EXIT[result.status])


@guard
def validate_cmd(
    domain: Path = typer.Argument(..., help="Domain file."),
    problem: Path = typer.Argument(..., help="Problem file."),
    plan_file: Path = typer.Argument(..., metavar="PLAN", help="Plan file (IPC format)."),
    out: Path | None = typer.Option(None, "-o", "--out", help="Write the JSON report here."),
    json_out: bool = JsonOpt,
    seed: int = SeedOpt,
) -> None:
    """Check a plan: preconditions, goal, trajectory constraints, preference violations."""
    import json

    from domains.files import write_atomic
    from planner.load import load_task
    from planner.plans import read_plan
    from planner.validate import validate

    d, p = load_task(domain, problem)
    result = validate(d, p, read_plan(plan_file))
    if out is not None:
        write_atomic(out, json.dumps(result.to_json(), indent=2) + "\n")
    if json_out:
        emit_json(result.to_json())
    elif result.valid:
        metric = "" if result.metric is None else f", metric {result.metric:g}"
        violated = f"; violated preferences: {', '.join(result.violated)}" if result.violated else ""
        stdout.print(f"valid plan ({result.length} steps{metric}){violated}", markup=False)
    else:
        assert result.failure is not None
        stdout.print(f"invalid plan: step {result.failure.step}: {result.failure.reason}", markup=False)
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

    rows = []
    for name in engine_names():
        engine = get_engine(name)
        rows.append({"name": name, "installed": engine.installed(), "features": list(engine.features),
                     "install": engine.install_hint})
    if out is not None:
        write_atomic(out, json.dumps(rows, indent=2) + "\n")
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
