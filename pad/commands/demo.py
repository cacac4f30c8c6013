"""`pad demo`: the whole pipeline on the paper's scenario, with a stage list and timings (rich)."""

from __future__ import annotations

import contextlib
from pathlib import Path

import typer
from rich.live import Live
from rich.table import Table

from pad.commands._common import JsonOpt, SeedOpt, emit_json, guard, stderr, stdout, verbosity


def _table(rows: list[tuple[str, str, str, str]]) -> Table:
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
    timeout: float = typer.Option(60.0, "--timeout", min=0.1, help="Planner time-out (s)."),
    seed: int = SeedOpt,
    json_out: bool = JsonOpt,
) -> None:
    """Run the paper's scenario end to end: demonstration -> recognition -> skill scripts -> plan -> Baxter -> report."""
    from pad import demo
    from pad.commands import execution

    # MuJoCo fixes its GL backend at import: choose EGL or OSMesa first, as `pad execute` does
    choose_gl = getattr(execution, "_choose_gl", None)
    if choose_gl is not None:
        choose_gl()
    config = demo.DemoConfig(out=out, quick=quick, seed=seed, planner=planner, timeout=timeout)
    rows: list[tuple[str, str, str, str]] = []
    show = not json_out and verbosity.level >= 0
    live = Live(_table(rows), console=stderr, refresh_per_second=4, transient=False)
    with live if show else contextlib.nullcontext():

        def start(name: str, title: str) -> None:
            rows.append((title, "[yellow]running[/yellow]", "", ""))
            if show:
                live.update(_table(rows))

        def end(rec: demo.StageRecord) -> None:
            mark = "[green]ok[/green]" if rec.status == "ok" else "[red]failed[/red]"
            rows[-1] = (rec.title, mark, f"{rec.seconds:.1f} s", rec.summary or rec.error)
            if show:
                live.update(_table(rows))

        run = demo.run_demo(config, on_start=start, on_end=end)
    code = demo.exit_code(run)
    if json_out:
        emit_json(demo.summary_json(run))
    elif verbosity.level >= 0:
        total = sum(r.seconds for r in run.records)
        stdout.print(f"report: {out / 'index.html'} ({total:.1f} s)", markup=False)
    if run.stopped is not None:
        stderr.print(f"error: stopped at stage {run.stopped.name}: {run.stopped.error}", markup=False)
        raise typer.Exit(code)


def register(app: typer.Typer) -> None:
    """Add `pad demo` to `app`."""
    app.command("demo")(guard(demo_cmd))
