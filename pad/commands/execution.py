"""`pad execute`: run a plan on the simulated Baxter, step by step until each postcondition holds."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import typer

from pad.commands._common import EXIT_NEGATIVE, JsonOpt, SeedOpt, emit_json, guard, info, stdout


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
        None, "--render", help="Write PNG key frames of the first trial here."
    ),
    export: Path | None = typer.Option(
        None, "--export", help="Write the first trial's joint trajectories (.npz, 100 Hz)."
    ),
    viewer: bool = typer.Option(
        False, "--viewer", help="Watch in MuJoCo's interactive viewer (needs a display)."
    ),
    out: Path | None = typer.Option(None, "-o", "--out", help="Write the JSON report here."),
    json_out: bool = JsonOpt,
    seed: int = SeedOpt,
) -> None:
    """Execute PLAN on the simulated robot; exit 1 when a step fails, 2 on bad input."""
    if render is not None:
        _choose_gl()
    if viewer and not _has_display():
        info("no display: --viewer needs one (set DISPLAY); running headless")
        viewer = False

    import json

    import numpy as np

    from domains.catalogue import load_catalogue
    from domains.errors import ExecutionError, InputError
    from domains.files import write_atomic
    from domains.skills import read_skill_script
    from executor import teaching
    from executor.export import export_npz
    from executor.grounding import check_primitives, ground
    from executor.run import Executor
    from executor.scene import random_setup
    from planner.load import load_task
    from planner.plans import read_plan
    from planner.validate import validate
    from robots import baxter

    dom, prob = load_task(domain, problem)
    the_plan = read_plan(plan)
    if not the_plan.steps:  # nothing would move, and "succeeded" would mislead
        raise InputError(f"{plan}: the plan has no steps")
    for i, step in enumerate(the_plan.steps, start=1):
        if dom.action(step.name) is None:
            known = ", ".join(a.name for a in dom.actions)
            raise ExecutionError(
                f"{plan}: step {i} {step} is not an action of domain '{dom.name}'; known: {known}"
            )
    verdict = validate(dom, prob, the_plan)
    partial = verdict.failure is not None and verdict.failure.step > len(the_plan.steps)
    if partial:  # every step applicable, the goal just not reached yet (a part of a plan)
        info(f"note: {plan} does not reach the goal of {problem}; executing its steps anyway")
    elif not verdict.valid:
        why = f": step {verdict.failure.step}: {verdict.failure.reason}" if verdict.failure else ""
        raise InputError(f"{plan}: the plan is not valid for {problem}{why}")
    script = read_skill_script(scripts)
    cat = load_catalogue(catalogue)
    steps = ground(the_plan, script)
    if primitives is not None:
        prims = teaching.load(primitives)
    else:
        info(f"primitives: the simulated teacher's (cache: {teaching.cache_dir()})")
        prims = teaching.cached(cat)
    check_primitives(steps, prims)
    objects = list(dict.fromkeys([*script.objects, *(s.tool for s in steps if s.tool)]))
    objects = [o for o in objects if o in cat]
    if "baseboard" not in objects:
        raise InputError(
            "the scripts name no baseboard: the executor needs the board the parts go on"
        )

    robot = baxter.load()
    reports: list[dict[str, Any]] = []
    for k in range(trials):
        rng = np.random.default_rng([seed, k])
        ex = Executor(
            cat, random_setup(cat, objects, rng), prims, robot=robot, seed=int(rng.integers(2**31))
        )
        ex.check_reachable(steps)
        renderer: Any = None
        if render is not None and k == 0:
            from executor.render import KeyframeRenderer

            renderer = KeyframeRenderer(ex.world, render)
            ex.on_keyframe = renderer
            renderer("start")
        handle = None
        if viewer and k == 0:
            import mujoco.viewer

            handle = mujoco.viewer.launch_passive(ex.world.model, ex.world.data)
            for d in ex.drivers.values():
                d.on_tick = handle.sync
        info(f"trial {k + 1}/{trials}: {len(steps)} steps")
        report = ex.execute(steps)
        for s in report.steps:
            mark = "ok" if s.success else f"FAILED ({s.cause})"
            info(
                f"  step {s.step} {s.text}: {mark}, {s.attempts} attempt(s)"
                + (
                    f", error {s.error_mm:.1f} mm {s.error_deg:.1f} deg"
                    if s.error_mm is not None
                    else ""
                )
            )
        if renderer is not None:
            renderer("end")
            renderer.close()
        if handle is not None:
            handle.close()
        if export is not None and k == 0:
            export_npz(ex.log, robot, export)
        reports.append(report.to_json())

    ok = [r["success"] for r in reports]
    result: dict[str, Any] = {
        "format": "pad.execution/1",
        "domain": str(domain),
        "problem": str(problem),
        "plan": str(plan),
        "seed": seed,
        "success": all(ok),
        "success_rate": sum(ok) / len(ok),
        "steps": reports[0]["steps"],
        "failure": reports[0]["failure"],
        "real_time_factor": reports[0]["real_time_factor"],
        "trials": reports,
    }
    if render is not None:
        result["render"] = str(render)
    if export is not None:
        result["export"] = str(export)
    if out is not None:
        write_atomic(out, json.dumps(result, indent=1) + "\n")
    if json_out:
        emit_json(result)
    elif out is None:
        stdout.print(
            f"execution {'succeeded' if result['success'] else 'failed'}: "
            f"{sum(ok)}/{len(ok)} trial(s), real-time factor {result['real_time_factor']:.2f}",
            markup=False,
        )
    if not result["success"]:
        raise typer.Exit(EXIT_NEGATIVE)


def register(app: typer.Typer) -> None:
    """Add this area's commands to `app`."""
    app.command("execute")(execute_cmd)
