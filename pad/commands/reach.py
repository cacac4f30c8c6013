"""`pad reach`: which parts each of the robot's arms reaches in a scene; the problem with those facts.

Also the scene check of `pad check --scene`: stated reach facts the geometry contradicts.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import typer

from domains.errors import InputError
from pad.commands._common import (
    JsonOpt,
    SeedOpt,
    check_output_file,
    emit_json,
    guard,
    stdout,
    wrote,
)

ArmsOpt = typer.Option(
    None, "--arms", help="Comma list of arms (left,right); default: every arm of the robot."
)


def parse_arms(text: str | None) -> list[str] | None:
    """``--arms`` as a list (None: every arm); InputError for names Baxter has no arm for."""
    if text is None:
        return None
    arms = [a.strip() for a in text.split(",") if a.strip()]
    bad = [a for a in arms if a not in ("left", "right")]
    if bad or not arms:
        raise InputError(f"--arms: unknown arm '{bad[0] if bad else text}'; known: left, right")
    return list(dict.fromkeys(arms))


def scene_inputs(
    scripts: Path, scene: Path | None, seed: int, primitives: Path | None, catalogue: Path | None
) -> tuple[Any, Any, Any, Any]:
    """(catalogue, skill script, scene Setup, primitives) as `pad execute` would have them."""
    from domains.catalogue import load_catalogue
    from domains.skills import read_skill_script
    from executor import teaching
    from executor.reach import scene_objects
    from executor.scene_file import read_scene, trial_setup

    cat = load_catalogue(catalogue)
    script = read_skill_script(scripts)
    if scene is not None:
        setup = read_scene(scene, cat)
    else:
        setup = trial_setup(cat, scene_objects(script, cat), seed)
    prims = teaching.load(primitives) if primitives is not None else teaching.cached(cat)
    return cat, script, setup, prims


def problem_text(script: Any, reach: Any, *, name: str, primitives: Any = None) -> str:
    """The assembly problem of ``script`` for the grippers of ``reach`` with its facts."""
    from domains.problem import build_problem

    return build_problem(script, name=name, grippers=tuple(reach.reach), reach=reach.reach,
                         primitives=primitives)


@guard
def reach_cmd(
    scripts: Path = typer.Argument(..., help="Skill scripts (pad.skill-script/1 JSON)."),
    scene: Path | None = typer.Option(
        None, "--scene", help="Scene (pad.scene/1 JSON or a folder holding scene.json); "
        "default: the scene of `pad execute`'s first trial with the same --seed."),
    arms: str | None = ArmsOpt,
    primitives: Path | None = typer.Option(
        None, "--primitives", help="Folder of learned primitives (DIR/<action>/); default: the simulated teacher's."),
    catalogue: Path | None = typer.Option(None, "--catalogue", help="Extra catalogue TOML."),
    problem: Path | None = typer.Option(None, "--problem", help="Write the problem with these reach facts here."),
    name: str = typer.Option("demo", "--name", help="PDDL problem name (with --problem)."),
    scene_out: Path | None = typer.Option(None, "--scene-out", help="Write the scene used (pad.scene/1) here."),
    json_out: bool = JsonOpt,
    seed: int = SeedOpt,
) -> None:
    """Per arm, the parts it reaches (IK on the poses of the script's steps) and why it misses the others."""
    from domains.files import write_atomic
    from executor.reach import reach_map
    from executor.scene_file import write_scene
    from robots import baxter

    arm_list = parse_arms(arms)
    check_output_file("--problem", problem, suffixes=(".pddl",))
    check_output_file("--scene-out", scene_out, suffixes=(".json",))
    cat, script, setup, prims = scene_inputs(scripts, scene, seed, primitives, catalogue)
    rm = reach_map(baxter.load(), cat, script, setup.placements, prims, arms=arm_list)
    text = problem_text(script, rm, name=name) if problem is not None else None
    if problem is not None and text is not None:
        write_atomic(problem, text)
    if scene_out is not None:
        write_scene(scene_out, setup)
    result = {
        "reach": {g: list(v) for g, v in rm.reach.items()},
        "misses": [{"arm": m.arm, "part": m.subject, "what": m.what, "where_m": list(m.where),
                    "ik_error_mm": round(m.error_m * 1e3, 1)} for m in rm.misses],
        "problem": str(problem) if problem else None,
    }
    if json_out:
        emit_json(result)
        return
    for g, parts in rm.reach.items():
        stdout.print(f"{g}: reaches {' '.join(parts) or 'nothing'}", markup=False)
    for m in rm.misses:
        stdout.print(f"  {m.message()}", markup=False)
    if problem is not None:
        wrote("problem", problem)


def reach_warnings(
    problem_file: Path, problem: Any, scene: Path, scripts: Path | None, seed: int = 0
) -> list[Any]:
    """A located warning (``domains.errors.PDDLWarning``) per stated reach fact of ``problem``
    that the robot's geometry in ``scene`` contradicts.

    ``scene`` is a pad.scene/1 file or a folder holding scene.json (pad learn's output, whose
    scripts.json is the default for ``scripts``).
    """
    from domains.errors import PDDLWarning
    from executor.reach import contradictions, reach_map
    from planner.model import Atom
    from robots import baxter

    if scripts is None:
        folder = scene if scene.is_dir() else scene.parent
        scripts = folder / "scripts.json"
        if not scripts.is_file():
            raise InputError(f"--scene {scene}: no scripts.json beside it; give --scripts")
    cat, script, setup, prims = scene_inputs(scripts, scene, seed, None, None)
    robot = baxter.load()
    rm = reach_map(robot, cat, script, setup.placements, prims)
    facts = [f for f in problem.init if isinstance(f, Atom) and f.pred == "gripper-can-reach" and len(f.args) == 2]
    where = {(f.args[0], f.args[1]): f.pos for f in facts}
    out = []
    for c in contradictions(list(where), rm, robot):
        pos = where[(c.gripper, c.part)]
        out.append(PDDLWarning(f"(gripper-can-reach {c.gripper} {c.part}) contradicts the geometry: {c.why}",
                               file=str(problem_file), line=pos.line if pos else 1, column=pos.col if pos else 1))
    return out


def register(app: typer.Typer) -> None:
    """Add this area's commands to `app`."""
    app.command("reach")(reach_cmd)
