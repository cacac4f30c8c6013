"""`pad execute`: run a plan on the simulated Baxter, step by step until each postcondition holds."""

from __future__ import annotations

import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import typer

from pad.commands._common import (
    EXIT_NEGATIVE,
    JsonOpt,
    SeedOpt,
    check_output_dir,
    check_output_file,
    emit_json,
    guard,
    info,
    stdout,
    wrote,
)


def _choose_gl() -> None:
    """Set MUJOCO_GL before mujoco is imported: EGL if it works here, else OSMesa."""
    if "MUJOCO_GL" in os.environ or "mujoco" in sys.modules:
        return
    probe = "import mujoco; c = mujoco.GLContext(8, 8); c.make_current(); c.free()"
    for backend in ("egl", "osmesa"):
        env = {**os.environ, "MUJOCO_GL": backend}
        try:
            ok = (
                subprocess.run(
                    [sys.executable, "-c", probe], env=env, capture_output=True, timeout=60
                ).returncode
                == 0
            )
        except (OSError, subprocess.TimeoutExpired):
            ok = False
        if ok:
            os.environ["MUJOCO_GL"] = backend
            return
    os.environ["MUJOCO_GL"] = "egl"  # the renderer will say clearly that it cannot start


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) or sys.platform in (
        "darwin",
        "win32",
    )


@guard
def execute_cmd(
    domain: Path = typer.Argument(..., help="Domain file (the assembly domain)."),
    problem: Path = typer.Argument(..., help="Problem file."),
    plan: Path = typer.Argument(..., help="Plan file (IPC format: one (action arg ...) per line)."),
    scripts: Path = typer.Option(..., "--scripts", help="Skill scripts (pad.skill-script/1 JSON)."),
    primitives: Path | None = typer.Option(
        None,
        "--primitives",
        help="Folder of learned primitives (DIR/<action>/); default: the simulated teacher's, cached.",
    ),
    catalogue: Path | None = typer.Option(
        None, "--catalogue", help="Extra catalogue TOML (objects added/overridden)."
    ),
    trials: int = typer.Option(
        1, "--trials", min=1, help="Executions, each with new random part poses and noise."
    ),
    render: Path | None = typer.Option(
        None, "--render", help="Write PNG key frames of the first trial into this folder."
    ),
    export: Path | None = typer.Option(
        None, "--export", help="Write the first trial's joint trajectories (.npz, 100 Hz)."
    ),
    viewer: bool = typer.Option(
        False, "--viewer", help="Watch in MuJoCo's interactive viewer (needs a display)."
    ),
    replan: bool = typer.Option(
        False, "--replan", help="Observe after every step and replan from what is seen (closed loop)."
    ),
    fault: str | None = typer.Option(
        None, "--fault", metavar="NAME@STEP",
        help="Inject a fault in the simulator: slip, push, tool-drop, out-of-reach, missing or undone, at a plan step.",
    ),
    problems: Path | None = typer.Option(
        None, "--problems", help="Write each replan's problem file (replan-<n>.pddl) into this folder."
    ),
    out: Path | None = typer.Option(None, "-o", "--out", help="Write the JSON report here."),
    json_out: bool = JsonOpt,
    seed: int = SeedOpt,
) -> None:
    """Execute PLAN on the simulated robot; exit 1 when a step fails (with --replan: when the goal
    is not reached), 2 on bad input."""
    check_output_dir("--render", render)
    check_output_dir("--problems", problems)
    check_output_file("--export", export, suffixes=(".npz",))
    check_output_file("--out", out)
    if render is not None:
        _choose_gl()
    if viewer and not _has_display():
        info("no display: --viewer needs one (set DISPLAY); running headless")
        viewer = False

    from executor import teaching
    from executor.execution import execute_plan, execution_document, prepare
    from robots import baxter

    inputs = _read_inputs(domain, problem, plan, scripts, catalogue, fault)
    cat = inputs.catalogue

    def prims() -> Any:
        if primitives is not None:
            return teaching.load(primitives)
        info(f"primitives: the simulated teacher's (cache: {teaching.cache_dir()})")
        return teaching.cached(cat)

    task = prepare(inputs.plan, inputs.script, cat, prims)
    robot = baxter.load()
    watching = _Watch(render, export, viewer, robot, trials, len(task.steps))
    closed = replan or inputs.fault is not None
    reports = (_closed_loop(task, inputs, robot, watching, replan=replan, trials=trials, seed=seed, problems=problems)
               if closed else
               execute_plan(task, robot, trials=trials, seed=seed, watch=watching.start, done=watching.done))
    about: dict[str, Any] = {"domain": str(domain), "problem": str(problem), "plan": str(plan)}
    if closed:
        about |= {"replan": replan, "fault": None if inputs.fault is None else str(inputs.fault)}
    result = execution_document(reports, seed=seed, **about)
    if render is not None:
        result["render"] = str(render)
    if export is not None:
        result["export"] = str(export)
    _emit(result, out, json_out)


@dataclass(frozen=True)
class _Inputs:
    """What `pad execute` read from its files, checked."""

    domain: Any
    problem: Any
    plan: Any
    script: Any
    catalogue: Any
    fault: Any


def _read_inputs(domain: Path, problem: Path, plan: Path, scripts: Path, catalogue: Path | None,
                 fault: str | None) -> _Inputs:
    """Read and check the task, the plan, the scripts, the catalogue and the --fault spec."""
    from domains.catalogue import load_catalogue
    from domains.skills import read_skill_script
    from executor.execution import check_plan
    from planner.load import load_task
    from planner.plans import read_plan

    dom, prob = load_task(domain, problem)
    the_plan = read_plan(plan)
    if check_plan(dom, prob, the_plan, name=str(plan), problem_name=str(problem)):
        info(f"note: {plan} does not reach the goal of {problem}; executing its steps anyway")
    script = read_skill_script(scripts)
    cat = load_catalogue(catalogue)
    spec = None
    if fault is not None:
        from executor.grounding import ground
        from executor.sim.faults import parse_fault

        spec = parse_fault(fault, ground(the_plan, script))
    return _Inputs(dom, prob, the_plan, script, cat, spec)


def _closed_loop(task: Any, inputs: _Inputs, robot: Any, watching: _Watch, *, replan: bool, trials: int, seed: int,
                 problems: Path | None) -> Any:
    """The trials with the loop closed (observe, replan) and the --fault injected."""
    from executor.recovery import execute_replanning

    return execute_replanning(
        task, inputs.domain, inputs.problem, inputs.script, inputs.plan, robot, trials=trials, seed=seed,
        fault=inputs.fault, replan=replan, problems_dir=problems, on_replan=_said_replan,
        watch=watching.start, done=watching.done,
    )


def _said_replan(k: int, r: Any) -> None:
    """A progress line per replan: where, why, and the new plan (or why none)."""
    new = f"a new plan of {len(r.plan)} steps" if r.plan else f"no plan ({r.status})"
    info(f"  replan {r.index} after step {r.after_step} ({r.time_s['total']:.2f} s): {new}; {r.reason}")


def _emit(result: dict[str, Any], out: Path | None, json_out: bool) -> None:
    """The document to --out and/or stdout (JSON or one line); exit 1 when a trial failed."""
    from executor.report import write_report

    if out is not None:
        write_report(out, result)
        wrote("execution report", out)
    if json_out:
        emit_json(result)
    elif out is None:
        ok = [t["success"] for t in result["trials"]]
        stdout.print(
            f"execution {'succeeded' if result['success'] else 'failed'}: "
            f"{sum(ok)}/{len(ok)} trial(s), real-time factor {result.get('real_time_factor') or 0.0:.2f}",
            markup=False,
        )
        first = result["trials"][0]
        if not first["success"] and first.get("failure"):
            stdout.print(f"  {first['failure']['cause']}: {first['failure']['detail']}", markup=False)
    if not result["success"]:
        raise typer.Exit(EXIT_NEGATIVE)


class _Watch:
    """What the command shows of the trials: progress lines, and for the first trial key frames
    (--render), the interactive viewer (--viewer) and the joint export (--export)."""

    def __init__(
        self, render: Path | None, export: Path | None, viewer: bool, robot: Any, trials: int, steps: int
    ) -> None:
        self.render, self.export, self.viewer, self.robot = render, export, viewer, robot
        self.trials, self.steps = trials, steps
        self.renderer: Any = None
        self.handle: Any = None

    def start(self, k: int, ex: Any) -> None:
        if self.render is not None and k == 0:
            from executor.sim.render import KeyframeRenderer

            self.renderer = KeyframeRenderer(ex.world, self.render)
            ex.on_keyframe = self.renderer
            self.renderer("start")
        if self.viewer and k == 0:
            import mujoco.viewer

            self.handle = mujoco.viewer.launch_passive(ex.world.model, ex.world.data)
            for d in ex.drivers.values():
                d.on_tick = self.handle.sync
        info(f"trial {k + 1}/{self.trials}: {self.steps} steps")

    def done(self, k: int, ex: Any, report: Any) -> None:
        for s in report.steps:
            mark = "ok" if s.success else f"FAILED ({s.cause})"
            error = "" if s.error_mm is None else f", error {s.error_mm:.1f} mm {s.error_deg:.1f} deg"
            info(f"  step {s.step} {s.text}: {mark}, {s.attempts} attempt(s){error}")
        if k != 0:
            return
        if self.renderer is not None:
            self.renderer("end")
            self.renderer.close()
            wrote("key frames", self.render or "")
        if self.handle is not None:
            self.handle.close()
        if self.export is not None:
            from executor.export import export_npz

            export_npz(ex.log, self.robot, self.export)
            wrote("joint trajectories", self.export)


def register(app: typer.Typer) -> None:
    """Add this area's commands to `app`."""
    app.command("execute")(execute_cmd)
