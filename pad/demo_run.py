"""The record of a `pad demo` run and its bookkeeping: configuration, stage records, the report
folder's rules, running stages in order, the exit code and the `--json` summary.

The stages themselves (what each one calls) are in `pad.demo`.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from domains.errors import InputError, PadError

REPORT_FORMAT = "pad.demo-report/1"
#: The artefacts every complete run writes.
ARTEFACTS = ("scripts.json", "problem.pddl", "plan.pddl", "execution.json", "index.md", "index.html")

@dataclass(frozen=True)
class DemoConfig:
    """What to run: report folder, reduced run, seed, planner and its time-out (s), closed loop."""

    out: Path
    quick: bool = False
    seed: int = 0
    planner: str = "fast-downward"
    timeout: float = 60.0
    scenario: str = "paper"
    replan: bool = True  # observe after every step and replan from what is seen (executor.closed_loop)


@dataclass(frozen=True)
class StageRecord:
    """One stage as it ran: status, wall and CPU seconds, one-line summary or error.

    status is 'ok', 'warning' (it ran, but its result differs from the simulation's truth or
    misses its target: ``warnings`` says where) or 'failed'.
    """

    name: str
    title: str
    status: str
    seconds: float
    cpu_seconds: float
    summary: str = ""
    error: str = ""
    exit_code: int = 0
    warnings: tuple[str, ...] = ()


@dataclass
class Run:
    """The run in progress: config, stage records, and each stage's outputs (JSON-able dicts + objects)."""

    config: DemoConfig
    records: list[StageRecord] = field(default_factory=list)
    data: dict[str, Any] = field(default_factory=dict)  # JSON-able, shown in the report
    objects: dict[str, Any] = field(default_factory=dict)  # live objects passed between stages
    figures: dict[str, list[str]] = field(default_factory=dict)  # stage -> PNG paths relative to out
    stopped: StageRecord | None = None
    started: float = field(default_factory=time.perf_counter)

    @property
    def out(self) -> Path:
        """The report folder."""
        return self.config.out

    def figure(self, stage: str, path: Path) -> None:
        """Record a PNG written by a stage (kept relative to the report folder)."""
        self.figures.setdefault(stage, []).append(path.relative_to(self.out).as_posix())


Stage = Callable[[Run], str]


def check_out(out: Path) -> None:
    """Refuse a report folder that is a file, or a non-empty folder other than a previous report."""
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder; choose another --out")
    if out.is_dir() and any(out.iterdir()):
        marker = out / "demo.json"
        try:
            ours = json.loads(marker.read_text(encoding="utf-8")).get("format") == REPORT_FORMAT
        except (OSError, ValueError, AttributeError):
            ours = False
        if not ours:
            raise InputError(f"{out}: not empty and not a previous `pad demo` report; choose another --out")


def prepare_out(out: Path) -> None:
    """Create the report folder; a previous demo report there is replaced, anything else refused."""
    check_out(out)
    if out.is_dir() and any(out.iterdir()):
        for name in ("demonstration", "figures"):
            shutil.rmtree(out / name, ignore_errors=True)
        for name in (*ARTEFACTS, "demo.json"):
            (out / name).unlink(missing_ok=True)
    out.mkdir(parents=True, exist_ok=True)


def run_stages(
    run: Run,
    stages: list[tuple[str, str, Stage]],
    on_start: Callable[[str, str], None] | None,
    on_end: Callable[[StageRecord], None] | None,
) -> None:
    """Run ``stages`` in order: record each, warn where it differs from the truth, write the report."""
    from pad import report, truth

    for name, title, fn in stages:
        if on_start is not None:
            on_start(name, title)
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            summary = fn(run)
            warned = tuple(truth.warnings(run, name))
            rec = StageRecord(name, title, "warning" if warned else "ok", time.perf_counter() - t0,
                              time.process_time() - c0, summary, warnings=warned)
        except PadError as err:
            rec = StageRecord(name, title, "failed", time.perf_counter() - t0, time.process_time() - c0,
                              error=one_line(str(err)), exit_code=int(err.exit_code))
        except MemoryError:
            rec = StageRecord(name, title, "failed", time.perf_counter() - t0, time.process_time() - c0,
                              error="out of memory", exit_code=3)
        run.records.append(rec)
        run.data["host"]["load_now"] = load_average()
        if rec.status == "failed":  # a warning is reported, the run goes on
            run.stopped = rec
        report.write_report(run)
        if on_end is not None:
            on_end(rec)
        if run.stopped is not None:
            break


def exit_code(run: Run) -> int:
    """0 when every stage succeeded, else the failed stage's code (a failed execution: 1)."""
    return 0 if run.stopped is None else run.stopped.exit_code


def summary_json(run: Run) -> dict[str, Any]:
    """The `pad demo --json` object: status, stages with timings, where it stopped, artefacts."""
    out = run.out
    return {
        "format": REPORT_FORMAT,
        "status": "stopped" if run.stopped is not None else (
            "warning" if any(r.warnings for r in run.records) else "ok"),
        "out": str(out),
        "quick": run.config.quick,
        "seed": run.config.seed,
        "stopped": None if run.stopped is None else {"stage": run.stopped.name, "reason": run.stopped.error,
                                                     "exit_code": run.stopped.exit_code},
        "stages": [{"name": r.name, "status": r.status, "seconds": round(r.seconds, 3),
                    "cpu_seconds": round(r.cpu_seconds, 3), "summary": r.summary, "error": r.error,
                    "warnings": list(r.warnings)}
                   for r in run.records],
        "total_seconds": round(sum(r.seconds for r in run.records), 3),
        "artefacts": [a for a in ARTEFACTS if (out / a).is_file()],
    }


def load_average() -> list[float] | None:
    """The host's 1, 5 and 15 minute load averages (None where there are none)."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:  # not on this platform
        return None


def one_line(text: str) -> str:
    """The non-empty lines of ``text`` joined with "; " (a report cell, a stage table row)."""
    lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
    return "; ".join(lines) if lines else "error"
