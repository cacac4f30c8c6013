"""`pad` commands for learning: primitive actions (GMM/GMR) and skill scripts from demonstrations."""

from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import typer

from domains.errors import InputError
from domains.files import write_atomic
from domains.vocabulary import ACTIONS
from pad.commands._common import (
    JsonOpt,
    SeedOpt,
    check_input_dir,
    check_input_file,
    check_output_dir,
    emit_json,
    guard,
    info,
    stderr,
    verbosity,
)

PAPER_PRIMITIVES = ("inserting", "hammering", "wrenching", "aligning", "screwing")


def _parse_actions(text: str | None, default: tuple[str, ...]) -> list[str]:
    if text is None:
        return list(default)
    names = [a.strip() for a in text.split(",") if a.strip()]
    bad = [a for a in names if a not in ACTIONS]
    if bad or not names:
        raise InputError(f"unknown action '{bad[0] if bad else text}'; known: {', '.join(sorted(ACTIONS))}")
    return names


def _summary(prim: Any) -> dict[str, Any]:
    """End-point accuracy and spread of a primitive in its own part frame (mm, deg)."""
    import numpy as np

    from domains.se3 import pose_error, quat_to_matrix

    traj = prim.generalize(np.eye(4))
    std = traj.position_std * 1e3
    rot_std = np.rad2deg(np.sqrt(np.clip(np.diagonal(traj.covariances[:, 3:, 3:], axis1=1, axis2=2), 0, None)))
    ends = prim.demos[:, -1, :]
    T_end = np.eye(4)
    T_end[:3, 3] = ends[:, 1:4].mean(axis=0)
    # mean end orientation: Markley mean (principal eigenvector of sum q q^T, sign-free)
    q = ends[:, 4:8]
    M = q.T @ q
    T_end[:3, :3] = quat_to_matrix(np.linalg.eigh(M)[1][:, -1])
    err_m, err_rad = pose_error(traj.poses[-1], T_end)
    return {
        "n_demos": prim.n_demos,
        "n_components": prim.n_components,
        "duration_s": round(prim.duration, 4),
        "start_std_mm": [round(float(x), 2) for x in std[0]],
        "end_std_mm": [round(float(x), 2) for x in std[-1]],
        "end_rot_std_deg": [round(float(x), 2) for x in rot_std[-1]],
        "end_error_mm": round(err_m * 1e3, 3),
        "end_error_deg": round(float(np.rad2deg(err_rad)), 3),
    }


def learn_primitives(
    demos: Path | None = typer.Argument(
        None, help="Folder DEMOS/<action>/*.csv|*.npz (columns t,x,y,z,qw,qx,qy,qz); omit with --simulated."
    ),
    out: Path = typer.Option(..., "-o", "--out", help="Output folder: one <action>/ primitive each, plus PNGs."),
    simulated: bool = typer.Option(False, "--simulated", help="Use the simulated kinesthetic teacher."),
    actions: str | None = typer.Option(
        None, "--actions", help="Comma list of actions (default: all in DEMOS; with --simulated the paper's five)."
    ),
    n_demos: int = typer.Option(8, "--n-demos", min=1, help="Demonstrations per action with --simulated."),
    components: int = typer.Option(3, "--components", min=1, help="Gaussians of each GMM (paper: 3)."),
    steps: int = typer.Option(40, "--steps", min=2, help="Samples each demonstration is normalised to (paper: 40)."),
    plots: bool = typer.Option(True, "--plots/--no-plots", help="Write Fig. 22/23-like PNGs."),
    json_out: bool = JsonOpt,
    seed: int = SeedOpt,
) -> None:
    """Learn one GMM/GMR primitive per action from kinesthetic demonstrations (paper 3.1, 5)."""
    from learning.kinesthetic import read_demonstrations, write_demonstrations
    from learning.plots import plot_primitive
    from learning.primitives import Primitive

    if simulated == (demos is not None):
        raise InputError("give either a DEMOS folder or --simulated (not both, not neither)")
    check_output_dir("--out", out)
    check_input_dir("DEMOS", demos)
    if demos is not None and out.resolve() == demos.resolve():
        raise InputError(f"{out}: output folder must differ from the demonstrations folder")
    if simulated:
        from perception.sim.teacher import teach

        names = _parse_actions(actions, PAPER_PRIMITIVES)
        data = {a: teach(a, n_demos=n_demos, seed=seed + i) for i, a in enumerate(names)}
        write_demonstrations(out / "demos", data)
    else:
        assert demos is not None
        data = read_demonstrations(demos)
        if actions is not None:
            names = _parse_actions(actions, ())
            missing = [a for a in names if a not in data]
            if missing:
                raise InputError(f"{demos}: no demonstrations of '{missing[0]}'; found: {', '.join(sorted(data))}")
            data = {a: data[a] for a in names}
    results: dict[str, Any] = {}
    from rich.progress import Progress

    with Progress(console=stderr, transient=True, disable=verbosity.level < 0 or json_out) as bar:
        task = bar.add_task("learning primitives", total=len(data))
        for action, items in data.items():
            bar.update(task, description=f"learning {action}")
            prim = Primitive.fit(items, n_components=components, n_steps=steps, action=action, seed=seed)
            folder = prim.save(out / action)
            entry = {"path": str(folder), **_summary(prim)}
            if plots:
                entry["plots"] = [str(p) for p in plot_primitive(prim, folder, stem=action)]
            results[action] = entry
            bar.advance(task)
    index = {"format": "pad.primitive-set/1", "actions": {a: a + "/" for a in results}, "seed": seed}
    write_atomic(out / "primitives.json", json.dumps(index, indent=2) + "\n")
    if json_out:
        emit_json({"out": str(out), "simulated": simulated, "primitives": results})
        return
    for action, r in results.items():
        info(
            f"{action:10s} {r['n_demos']} demos  end std {r['end_std_mm']} mm, rot std {r['end_rot_std_deg']} deg, "
            f"end error {r['end_error_mm']:.2f} mm / {r['end_error_deg']:.2f} deg"
        )
    info(f"wrote {len(results)} primitives to {out}")


def _templates(folder: Path | None, ids: list[str]) -> dict[str, Any]:
    """Recognition templates: DIR/<id>.ply or DIR/<id>/*.ply, else the simulated rig's scans."""
    from perception.io import read_cloud

    if folder is None:
        from platformdirs import user_cache_dir

        from learning.evidence import rig_templates

        return dict(rig_templates(ids, cache_dir=Path(user_cache_dir("pad")) / "templates"))
    if not folder.is_dir():
        raise InputError(f"{folder}: no such templates folder (holds <id>.ply or <id>/*.ply)")
    out: dict[str, Any] = {}
    for p in sorted(folder.iterdir()):
        if p.is_file() and p.suffix.lower() in (".ply", ".pcd"):
            out.setdefault(p.stem, []).append(read_cloud(p))
        elif p.is_dir():
            clouds = [read_cloud(f) for f in sorted(p.iterdir()) if f.suffix.lower() in (".ply", ".pcd")]
            if clouds:
                out.setdefault(p.name, []).extend(clouds)
    if not out:
        raise InputError(f"{folder}: no templates (<id>.ply or <id>/*.ply)")
    return out


def learn(
    demos: list[Path] = typer.Argument(..., help="Demonstration folder(s) of one task."),
    out: Path = typer.Option(..., "-o", "--out", help="Output folder: scripts.json, problem.pddl (+ per-demo scripts)."),
    templates: Path | None = typer.Option(
        None, "--templates", help="Recognition templates DIR/<id>.ply|<id>/*.ply (default: the simulated rig's)."
    ),
    actions_model: Path | None = typer.Option(
        None, "--actions-model", help="HMM model folder from `pad train-actions` (default: trained once, cached)."
    ),
    catalogue: Path | None = typer.Option(None, "--catalogue", help="Extra catalogue TOML with your own objects."),
    name: str = typer.Option("demo", "--name", help="PDDL problem name."),
    scene: Path | None = typer.Option(
        None, "--scene", help="The robot's scene for the reach facts (pad.scene/1 or a folder with scene.json); "
        "default: the first demonstration's scene.json, else `pad execute`'s first trial with the same --seed."),
    arms: str | None = typer.Option(
        None, "--arms", help="Comma list of the robot's arms the problem may use (left,right); default: every arm."),
    json_out: bool = JsonOpt,
    seed: int = SeedOpt,
) -> None:
    """Skill scripts and a PDDL 3.0 problem from demonstration folder(s) (paper 3.3-3.5)."""
    from domains.catalogue import load_catalogue
    from domains.problem import build_problem
    from domains.skills import write_skill_script
    from learning.induce import LEARN_STAGES, learn_demonstration, read_demo_folder
    from pad.commands.reach import parse_arms
    from perception.recognition import Recognizer

    for d in demos:
        if out.resolve() == d.resolve():
            raise InputError(f"{out}: output folder must differ from the demonstration folder")
    check_output_dir("--out", out)
    check_input_file("--catalogue", catalogue)
    check_input_dir("--templates", templates)
    check_input_dir("--actions-model", actions_model)
    arm_list = parse_arms(arms)
    if scene is None and (demos[0] / "scene.json").is_file():
        scene = demos[0]
    cat = load_catalogue(catalogue) if catalogue is not None else load_catalogue()
    if scene is not None:
        from executor.scene_file import read_scene

        read_scene(scene, cat)  # a bad scene fails before the work starts
    folders = [read_demo_folder(d) for d in demos]  # read everything first: bad input fails fast
    recognizer = _action_recognizer(actions_model, seed)
    finder = Recognizer(_templates(templates, cat.ids()), seed=seed)
    scripts: list[Any] = []
    report: list[dict[str, Any]] = []
    from rich.progress import Progress

    with Progress(console=stderr, transient=True, disable=verbosity.level < 0 or json_out) as bar, \
            _registration_pool() as pool:
        task = bar.add_task("learning", total=len(folders) * len(LEARN_STAGES))
        for k, demo in enumerate(folders):
            def stage(i: int, k: int = k, name: str = demo.path.name) -> None:
                bar.update(task, completed=k * len(LEARN_STAGES) + i, description=f"{name}: {LEARN_STAGES[i]}")

            learned = learn_demonstration(demo, finder.find, recognizer, cat, seed=seed + 1000 * k, stage=stage,
                                          pool=pool)
            bar.update(task, completed=(k + 1) * len(LEARN_STAGES))
            scripts.append(learned.script)
            if len(folders) > 1:
                write_skill_script(out / f"scripts_{k + 1}.json", learned.script)
            report.append(_learned_row(learned))
    write_skill_script(out / "scripts.json", scripts[0])
    reach = _reach(out / "scripts.json", scene, seed, arm_list, catalogue)
    problem = build_problem(scripts if len(scripts) > 1 else scripts[0], name=name, grippers=tuple(reach.reach),
                            reach=reach.reach)
    write_atomic(out / "problem.pddl", problem)
    result = {"out": str(out), "scripts": str(out / "scripts.json"), "problem": str(out / "problem.pddl"),
              "demonstrations": report}
    if json_out:
        emit_json(result)
        return
    for r in report:
        info(f"{r['demo']}:")
        for i, st in enumerate(r["steps"], start=1):
            info(f"  S{i} = <{st['action']}, {st['tool'] or 'N/A'}, {st['part']}, {st['reference']}, "
                 f"{st['translation_mm']} mm, {st['euler_deg']} deg>")
    info(f"wrote {out / 'scripts.json'} and {out / 'problem.pddl'}")


@contextlib.contextmanager
def _registration_pool() -> Iterator[Any]:
    """Worker processes for the state registrations (the learned script is the same without them)."""
    from domains.workers import default_workers, worker_pool

    workers = default_workers()
    if workers < 2:
        yield None
        return
    try:
        pool = worker_pool(workers, blas_threads=1, import_main=False)
    except OSError:  # no processes here: everything runs in this one
        yield None
        return
    try:
        yield pool
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _action_recognizer(actions_model: Path | None, seed: int) -> Any:
    """The ActionRecognizer over the given HMM model folder, or the paper-configured HMMs
    (trained once into the user cache)."""
    from learning.action_models import action_recognizer, trained_hmm

    if actions_model is not None:
        from learning.actions.hmm import HMMClassifier

        hmm = HMMClassifier.load(actions_model)
    else:
        from platformdirs import user_cache_dir

        info("action models: loading (or training once) the paper-configured HMMs")
        hmm = trained_hmm(seed=0, cache_dir=Path(user_cache_dir("pad")) / "models")
    return action_recognizer(hmm, seed=seed)


def _learned_row(learned: Any) -> dict[str, Any]:
    """One demonstration's part of `pad learn`'s report: its objects and steps."""
    return {
        "demo": str(learned.demo.path),
        "objects": {o.folder: {"id": o.name, "kind": o.kind, "confidence": round(o.confidence, 4)}
                    for o in learned.objects},
        "steps": [_step_row(s) for s in learned.script.steps],
    }


def _step_row(step: Any) -> dict[str, Any]:
    """One learned step as `pad learn` reports it (state in mm and degrees, 2 decimals)."""
    state = step.state.to_json()
    return {"action": step.action, "tool": step.tool, "part": step.part, "reference": step.reference,
            "result": step.result, "translation_mm": [round(x, 2) for x in state["translation_mm"]],
            "euler_deg": [round(x, 2) for x in state["euler_deg"]], "confidence": dict(step.confidence)}


def _reach(scripts: Path, scene: Path | None, seed: int, arms: list[str] | None, catalogue: Path | None) -> Any:
    """The reach facts of the executed script (the first demonstration's) in the robot's scene,
    which is written beside it (scene.json) for `pad check --scene` and `pad execute`."""
    from executor.reach import reach_map
    from executor.scene_file import SCENE_FILE, write_scene
    from pad.commands.reach import scene_inputs
    from robots import baxter

    cat, script, setup, prims = scene_inputs(scripts, scene, seed, None, catalogue)
    write_scene(scripts.parent / SCENE_FILE, setup)
    return reach_map(baxter.load(), cat, script, setup.placements, prims, arms=arms)


def register(app: typer.Typer) -> None:
    """Add this area's commands to `app`."""
    app.command("learn-primitives")(guard(learn_primitives))
    app.command("learn")(guard(learn))
