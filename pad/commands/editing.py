"""`pad` commands for the domain writer's loop: explain (why no plan) and lsp (the language server)."""

from __future__ import annotations

from pathlib import Path

import typer

from pad.commands._common import (
    EXIT_ENGINE,
    EXIT_NEGATIVE,
    JsonOpt,
    SeedOpt,
    emit_json,
    guard,
    stdout,
)

_STATUS_EXIT = {"solvable": 0, "unsolvable": EXIT_NEGATIVE, "timeout": EXIT_ENGINE}


@guard
def explain_cmd(
    domain: Path = typer.Argument(..., help="Domain file."),
    problem: Path = typer.Argument(..., help="Problem file."),
    planner: str = typer.Option("fast-downward", "--planner", help="Engine deciding solvability (see `pad planners`)."),
    timeout: float = typer.Option(60.0, "--timeout", help="Seconds for the whole explanation (status timeout, exit 3)."),
    out: Path | None = typer.Option(None, "-o", "--out", help="Write the JSON report here."),
    json_out: bool = JsonOpt,
    seed: int = SeedOpt,
) -> None:
    """Why there is no plan: unreachable goals with the chain that stops, dead actions, conflicting constraints.

    Exit 1 with the explanation when the problem is unsolvable, 0 ("solvable", plan length) when a
    plan exists, 3 when the search ran out of time.
    """
    import json

    from domains.errors import InputError
    from domains.files import write_atomic
    from planner.engines import get_engine
    from planner.explain import explain
    from planner.load import load_task

    if timeout <= 0:
        raise InputError(f"--timeout must be positive, got {timeout}")
    get_engine(planner)  # an unknown planner is a usage error before any work
    d, p = load_task(domain, problem)
    result = explain(d, p, planner=planner, timeout=timeout, domain_file=str(domain), problem_file=str(problem))
    if out is not None:
        write_atomic(out, json.dumps(result.to_json(), indent=2) + "\n")
    if json_out:
        emit_json(result.to_json())
    else:
        for line in result.lines():
            stdout.print(line, markup=False)
    raise typer.Exit(_STATUS_EXIT[result.status])


@guard
def lsp_cmd() -> None:
    """The PDDL language server on stdin/stdout, for editors (see docs/editors.md)."""
    from planner.lsp.server import serve

    serve()


def register(app: typer.Typer) -> None:
    """Add this area's commands to `app`."""
    app.command("explain")(explain_cmd)
    app.command("lsp")(lsp_cmd)
