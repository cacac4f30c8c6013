"""`pad reproduce` (paper tables on the simulated rig) and `pad demo` (the whole pipeline)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import typer
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from domains.errors import InputError
from domains.files import write_atomic
from pad import runner
from pad.commands._common import (
    JsonOpt,
    SeedOpt,
    emit_json,
    guard,
    json_default,
    stderr,
    stdout,
    verbosity,
)


def reproduce_tables(
    names: list[str],
    *,
    quick: bool,
    seed: int,
    workers: int,
    ray_address: str | None,
    out: Path,
    show_progress: bool,
) -> dict[str, Any]:
    """Run each named table's trials, write `<name>.json`, `<name>.md` and PNGs under ``out``."""
    summaries: dict[str, Any] = {}
    for name in names:
        table = runner.load_table(name)
        specs = table.trials(quick, seed)
        results: list[Any] = [None] * len(specs)
        with Progress(
            TextColumn(f"[bold]{name}[/bold]"),
            BarColumn(),
            MofNCompleteColumn(),
            TimeElapsedColumn(),
            console=stderr,
            disable=not show_progress,
            transient=False,
        ) as progress:
            task = progress.add_task(name, total=len(specs))
            for i, result in runner.run_trials(table.run, specs, workers=workers, ray_address=ray_address):
                results[i] = result
                progress.advance(task)
        summary = table.summarize(results)
        summary.setdefault("table", name)
        summary.setdefault("quick", quick)
        summary.setdefault("seed", seed)
        out.mkdir(parents=True, exist_ok=True)
        pngs = table.plot(summary, out)
        summary["figures"] = [str(p) for p in pngs]
        write_atomic(out / f"{name}.json", json.dumps(summary, indent=2, default=json_default) + "\n")
        write_atomic(out / f"{name}.md", str(summary.get("markdown", "")) + "\n")
        summaries[name] = summary
    return summaries


ORDER = ["table1", "table2", "table3", "table5", "states", "table6"]


def register(app: typer.Typer) -> None:
    """Add `pad reproduce` (and later `pad demo`)."""

    @app.command("reproduce")
    @guard
    def reproduce(
        table: str = typer.Argument("all", help=f"One of {', '.join(ORDER)} or all."),
        quick: bool = typer.Option(False, "--quick", help="A reduced number of trials."),
        workers: int = typer.Option(1, "--workers", min=1, help="Local worker processes."),
        ray: str = typer.Option(None, "--ray", help="Ray cluster address ('local' starts one)."),
        out: Path = typer.Option(Path("pad-reproduce"), "-o", "--out", help="Folder for JSON, markdown, PNG."),
        seed: int = SeedOpt,
        as_json: bool = JsonOpt,
    ) -> None:
        """Regenerate the paper's tables on the simulated rig, side by side with the paper's numbers."""
        names = ORDER if table == "all" else [table]
        for n in names:
            if n not in runner.TABLES:
                raise InputError(f"unknown table {n!r}; known: {', '.join([*ORDER, 'all'])}")
        summaries = reproduce_tables(
            names,
            quick=quick,
            seed=seed,
            workers=workers,
            ray_address=ray,
            out=out,
            show_progress=verbosity.level >= 0 and not as_json,
        )
        if as_json:
            emit_json({"tables": summaries, "out": str(out)})
        else:
            for name, summary in summaries.items():
                stdout.print(f"\n## {name}\n", markup=False)
                stdout.print(str(summary.get("markdown", "")), markup=False)
