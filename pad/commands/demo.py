"""`pad demo`: the whole pipeline on the paper's scenario, with a stage list and timings (rich)."""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import TYPE_CHECKING

import typer

if TYPE_CHECKING:
    from rich.table import Table

from pad.commands._common import (
    JsonOpt,
    SeedOpt,
    check_number,
    check_output_dir,
    emit_json,
    end_live,
    error_lines,
    guard,
    said_where,
    stderr,
    stdout,
    verbosity,
)

_MARKS = {"ok": "[green]ok[/green]", "warning": "[yellow]warning[/yellow]", "failed": "[red]failed[/red]"}


def _table(rows: list[tuple[str, str, str, str]]) -> Table:
    from rich.table import Table

    t = Table(title="pad demo", show_lines=False, expand=False)
    for col in ("stage", "status", "time", "result"):
        t.add_column(col, overflow="fold")
    for r in rows:
        t.add_row(*r)
    return t


def demo_cmd(
    out: Path = typer.Option(Path("pad-demo"), "-o", "--out", help="Report folder (created; a previous report is replaced)."),
    quick: bool = typer.Option(False, "--quick", help="Reduced run: fewer views and samples, smaller renders."),
    planner: str = typer.Option("fast-downward", "--planner", help="Planner engine (see `pad planners`)."),
    timeout: float = typer.Option(60.0, "--timeout", help="Planner time-out (s), positive."),
    replan: bool = typer.Option(True, "--replan/--no-replan", help="Observe after every step and replan from what is seen."),
    seed: int = SeedOpt,
    json_out: bool = JsonOpt,
) -> None:
    """Run the paper's scenario end to end: demonstration -> recognition -> skill scripts -> plan -> Baxter -> report."""
    from pad import demo
    from pad.commands import execution
    from planner.engines import get_engine

    check_number("--timeout", timeout, positive=True)
    check_output_dir("--out", out)
    demo.check_out(out)
    get_engine(planner)  # an unknown planner fails now, not after the demonstration

    # MuJoCo fixes its GL backend at import: choose EGL or OSMesa first, as `pad execute` does
    choose_gl = getattr(execution, "_choose_gl", None)
    if choose_gl is not None:
        choose_gl()
    config = demo.DemoConfig(out=out, quick=quick, seed=seed, planner=planner, timeout=timeout, replan=replan)
    rows: list[tuple[str, str, str, str]] = []
    show = not json_out and verbosity.level >= 0
    from rich.live import Live

    live = Live(_table(rows), console=stderr, refresh_per_second=4, transient=False)
    with live if show else contextlib.nullcontext():

        def start(name: str, title: str) -> None:
            rows.append((title, "[yellow]running[/yellow]", "", ""))
            if show:
                live.update(_table(rows))

        def end(rec: demo.StageRecord) -> None:
            mark = _MARKS.get(rec.status, rec.status)
            result = rec.summary or rec.error
            if rec.warnings:
                result += "; warning: " + "; ".join(rec.warnings)
            rows[-1] = (rec.title, mark, f"{rec.seconds:.1f} s", result)
            if show:
                live.update(_table(rows))

        run = demo.run_demo(config, on_start=start, on_end=end)
    if show:
        end_live(stderr)
    code = demo.exit_code(run)
    if json_out:
        emit_json(demo.summary_json(run))
    elif verbosity.level >= 0:
        total = sum(r.seconds for r in run.records)
        stdout.print(f"report: {out / 'index.html'} ({total:.1f} s)", markup=False)
        said_where(out)
    if run.stopped is not None:  # the one error line (the JSON summary above already says where)
        for line in error_lines(f"stopped at stage {run.stopped.name}: {run.stopped.error}"):
            stderr.print(line, markup=False)
        raise typer.Exit(code)


def register(app: typer.Typer) -> None:
    """Add `pad demo` to `app`."""
    app.command("demo")(guard(demo_cmd))
