"""`pad scan` (simulated turntable scan to PLY) and `pad demonstrate` (simulated demonstration folder)."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import typer

from pad.commands._common import (
    JsonOpt,
    SeedOpt,
    check_input_file,
    check_output_dir,
    check_output_file,
    emit_json,
    guard,
    info,
    stderr,
    verbosity,
)

if TYPE_CHECKING:
    from domains.catalogue import Catalogue

CatalogueOpt = typer.Option(None, "--catalogue", help="Extra catalogue TOML with your own objects.")


def _catalogue(path: Path | None) -> Catalogue:
    from domains.catalogue import load_catalogue

    return load_catalogue(path) if path is not None else load_catalogue()


def scan_cmd(
    obj: str = typer.Argument(..., metavar="OBJECT", help="Catalogue id (e.g. bolt) or an assembled part of the scenario (cp1..)."),
    out: Path = typer.Option(..., "-o", "--out", help="Output PLY (fused model in the turntable frame)."),
    views: int = typer.Option(8, "--views", min=1, max=72, help="Views over one full turn."),
    scenario: str = typer.Option("paper", "--scenario", help="Scenario whose assembled parts cp<i> can be scanned."),
    catalogue: Path | None = CatalogueOpt,
    no_icp: bool = typer.Option(False, "--no-icp", help="Fuse with the known angles only."),
    seed: int = SeedOpt,
    json_out: bool = JsonOpt,
) -> None:
    """Scan one object (or assembled part) on the simulated turntable and write the fused model."""
    import numpy as np

    from domains.vocabulary import is_composite
    from perception.io import write_cloud
    from perception.meshes import object_mesh, resting_pose
    from perception.sim.camera import Body
    from perception.sim.demonstration import composite_bodies, scenario_script, shininess
    from perception.sim.turntable import Turntable, scan_model

    check_output_file("--out", out, suffixes=(".ply", ".pcd"))
    check_input_file("--catalogue", catalogue)
    cat = _catalogue(catalogue)
    if is_composite(obj):
        bodies, T = composite_bodies(cat, scenario_script(scenario), obj)
    else:
        spec = cat.get(obj)
        T = resting_pose(spec)
        bodies = [Body(object_mesh(spec), T, spec.id, shininess(spec))]
    info(f"scanning {obj}: {views} views")
    model, vs, angles = scan_model(Turntable().scanning(), bodies, views, seed=seed, refine_icp=not no_icp)
    write_cloud(out, model)
    result = {
        "object": obj, "out": str(out), "points": int(len(model)), "views": int(views),
        "views_with_points": int(sum(1 for v in vs if len(v))), "frame": "turntable",
        "T_turntable_obj": np.asarray(T).tolist(), "seed": seed,
    }
    if json_out:
        emit_json(result)
    else:
        info(f"wrote {out} ({result['points']} points, model in the turntable frame)")


def demonstrate_cmd(
    out: Path = typer.Option(..., "-o", "--out", help="Demonstration folder to create (must not exist or be empty)."),
    scenario: str = typer.Option("paper", "--scenario", help="Scenario name (domains/assembly/scenarios) or a skill-script JSON."),
    subject: int = typer.Option(0, "--subject", min=0, help="Simulated demonstrator (style of motion)."),
    catalogue: Path | None = CatalogueOpt,
    part_views: int = typer.Option(8, "--part-views", min=2, max=72, help="Turntable views per part (tools: 2 or 4)."),
    state_views: int = typer.Option(8, "--state-views", min=1, max=72, help="Turntable views per assembled part."),
    seed: int = SeedOpt,
    json_out: bool = JsonOpt,
) -> None:
    """Simulate a demonstration on the virtual PAD rig and write its folder.

    The folder holds meta.json, turntable/<id>/*.ply, skeleton.npz, states/step_<i>.ply and
    truth.json (what was simulated; `pad learn` never reads it): the format `pad learn` reads.
    """
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    from perception.sim.demonstration import DemoOptions, write_demonstration

    check_output_dir("--out", out, empty=True)
    check_input_file("--catalogue", catalogue)

    opts = DemoOptions(part_views=part_views, state_views=state_views)
    with Progress(SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn(), console=stderr,
                  disable=json_out or verbosity.level < 0, transient=True) as progress:
        task = progress.add_task("demonstration", total=None)
        res = write_demonstration(out, scenario=scenario, subject=subject, seed=seed, catalogue=_catalogue(catalogue),
                                  options=opts, progress=lambda m: progress.update(task, description=m))
    summary = {"out": str(res.path), "scenario": scenario, "subject": subject, "seed": seed,
               "objects": list(res.objects), "steps": res.steps, "skeleton_samples": res.samples}
    if json_out:
        emit_json(summary)
    else:
        info(f"wrote {res.path}: {len(res.objects)} objects, {res.steps} steps, {res.samples} skeleton samples")


def register(app: typer.Typer) -> None:
    """Add `pad scan` and `pad demonstrate`."""
    app.command("scan")(guard(scan_cmd))
    app.command("demonstrate")(guard(demonstrate_cmd))
