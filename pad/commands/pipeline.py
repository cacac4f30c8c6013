"""`pad reproduce` (paper tables on the simulated rig) and `pad demo` (the whole pipeline)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

if TYPE_CHECKING:
    from pad import journal

from domains.errors import InputError
from domains.files import write_atomic
from pad.commands._common import (
    JsonOpt,
    SeedOpt,
    check_output_dir,
    emit_json,
    end_live,
    guard,
    info,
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
    resume: bool = False,
    max_trials: int | None = None,
) -> dict[str, Any]:
    """Run each named table's trials, write `<name>.json`, `<name>.md` and PNGs under ``out``.

    Every finished trial goes to `<name>.trials.jsonl` at once; ``resume`` skips the trials
    a journal of the same run already holds. Trials run interleaved (`runner.interleaved`);
    ``max_trials`` stops after that many new ones and summarises those done so far.
    """
    from pad import journal, runner

    summaries: dict[str, Any] = {}
    out.mkdir(parents=True, exist_ok=True)
    for name in names:
        table = runner.load_table(name)
        specs = table.trials(quick, seed)
        head = journal.header(name, quick=quick, seed=seed, specs=specs)
        with journal.Journal(out / f"{name}.trials.jsonl", head, resume=resume, default=json_default) as log:
            todo = [i for i in runner.interleaved(len(specs)) if i not in log.done]
            if max_trials is not None:
                todo = todo[:max_trials]
            _run_logged(name, table, specs, todo, log, workers=workers, ray_address=ray_address,
                        show_progress=show_progress)
            done = sorted(log.done)
        # Summaries see results as read back from the journal, resumed or not: the same table.
        results = [log.done[i] for i in done]
        summary = table.summarize(results)
        summary.setdefault("table", name)
        summary.setdefault("quick", quick)
        summary.setdefault("seed", seed)
        summary["complete"] = len(done) == len(specs)
        summary["trials_done"] = len(done)
        summary["trials"] = len(specs)
        if not summary["complete"]:
            summary["markdown"] = (f"Partial run: {len(done)} of {len(specs)} trials (go on with --resume).\n\n"
                                   + str(summary.get("markdown", "")))
        pngs = table.plot(summary, out)
        summary["figures"] = [str(p) for p in pngs]
        write_atomic(out / f"{name}.json", json.dumps(summary, indent=2, default=json_default) + "\n")
        write_atomic(out / f"{name}.md", str(summary.get("markdown", "")) + "\n")
        summaries[name] = summary
    return summaries


def _run_logged(
    name: str, table: Any, specs: list[Any], todo: list[int], log: journal.Journal, *,
    workers: int, ray_address: str | None, show_progress: bool,
) -> None:
    """Run the trials ``todo`` (in that order), logging each as it finishes, with a progress bar."""
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from pad import runner

    with Progress(
        TextColumn(f"[bold]{name}[/bold]"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=stderr,
        disable=not show_progress,
        transient=False,
    ) as progress:
        task = progress.add_task(name, total=len(specs), completed=len(log.done))
        for i, result in runner.run_trials(table.run, specs, workers=workers, ray_address=ray_address, order=todo):
            log.add(i, result)
            progress.advance(task)
    if show_progress:
        end_live(stderr)


ORDER = ["table1", "table2", "table3", "table5", "states", "table6", "two-arms"]
#: Tables run only when named (not part of ``all``): the faults protocol and Table 6 closed loop.
EXTRA = ["faults", "table6-replan"]


def register(app: typer.Typer) -> None:
    """Add `pad reproduce` (and later `pad demo`)."""

    @app.command("reproduce")
    @guard
    def reproduce(
        table: str = typer.Argument("all", help=f"One of {', '.join([*ORDER, *EXTRA])} or all (all: {', '.join(ORDER)})."),
        quick: bool = typer.Option(False, "--quick", help="A reduced number of trials."),
        workers: int = typer.Option(1, "--workers", min=1, help="Local worker processes."),
        ray: str = typer.Option(None, "--ray", help="Ray cluster address ('local' starts one)."),
        out: Path = typer.Option(Path("pad-reproduce"), "-o", "--out", help="Folder for JSON, markdown, PNG."),
        resume: bool = typer.Option(
            False, "--resume", help="Skip the trials OUT/<table>.trials.jsonl of the same run already holds."),
        max_trials: int = typer.Option(
            None, "--max-trials", min=1, help="Run at most this many new trials, then summarise those done."),
        seed: int = SeedOpt,
        as_json: bool = JsonOpt,
    ) -> None:
        """Regenerate the paper's tables on the simulated rig, side by side with the paper's numbers."""
        from pad import runner

        names = ORDER if table == "all" else [table]
        for n in names:
            if n not in runner.TABLES:
                raise InputError(f"unknown table {n!r}; known: {', '.join([*ORDER, *EXTRA, 'all'])}")
        check_output_dir("--out", out)
        summaries = reproduce_tables(
            names,
            quick=quick,
            seed=seed,
            workers=workers,
            ray_address=ray,
            out=out,
            show_progress=verbosity.level >= 0 and not as_json,
            resume=resume,
            max_trials=max_trials,
        )
        if as_json:
            emit_json({"tables": summaries, "out": str(out)})
        else:
            for name, summary in summaries.items():
                stdout.print(f"\n## {name}\n", markup=False)
                stdout.print(str(summary.get("markdown", "")), markup=False)
        for name, summary in summaries.items():
            files = [out / f"{name}.md", out / f"{name}.json", out / f"{name}.trials.jsonl", *summary["figures"]]
            info(f"wrote {', '.join(str(f) for f in files)}")
