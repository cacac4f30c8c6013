"""`pad` commands for learning: primitive actions (GMM/GMR) and skill scripts from demonstrations."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import typer
from rich.progress import Progress

from domains.errors import InputError
from domains.files import write_atomic
from domains.vocabulary import ACTIONS
from pad.commands._common import JsonOpt, SeedOpt, emit_json, guard, info, stderr, verbosity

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
    n_demos: int = typer.Option(8, "--n-demos", help="Demonstrations per action with --simulated."),
    components: int = typer.Option(3, "--components", help="Gaussians of each GMM (paper: 3)."),
    steps: int = typer.Option(40, "--steps", help="Samples each demonstration is normalised to (paper: 40)."),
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
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder")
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
    import json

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


def register(app: typer.Typer) -> None:
    """Add this area's commands to `app`."""
    app.command("learn-primitives")(guard(learn_primitives))
