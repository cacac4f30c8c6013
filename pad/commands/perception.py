"""`pad` commands for perception: `pad recognize`, `pad register`."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import typer

if TYPE_CHECKING:
    import numpy as np

from domains.errors import InputError
from pad.commands._common import (
    EXIT_NEGATIVE,
    JsonOpt,
    SeedOpt,
    check_output_file,
    emit_json,
    guard,
    info,
    stdout,
)


def _read(path: Path) -> np.ndarray:
    from perception.io import read_cloud

    return read_cloud(path)


def _templates(folder: Path) -> dict[str, list[np.ndarray]]:
    """`<id>.ply` / `<id>.pcd` files or `<id>/*.ply|pcd` folders -> id -> clouds."""
    if not folder.is_dir():
        raise InputError(f"{folder}: not a folder of templates (<id>.ply or <id>/*.ply)")
    out: dict[str, list[np.ndarray]] = {}
    for entry in sorted(folder.iterdir()):
        if entry.is_file() and entry.suffix.lower() in (".ply", ".pcd"):
            out.setdefault(entry.stem, []).append(_read(entry))
        elif entry.is_dir():
            files = sorted(p for p in entry.iterdir() if p.suffix.lower() in (".ply", ".pcd"))
            if files:
                out.setdefault(entry.name, []).extend(_read(p) for p in files)
    if not out:
        raise InputError(f"{folder}: no templates found (expected <id>.ply or <id>/*.ply)")
    return out


@guard
def recognize_cmd(
    scene: Path = typer.Argument(..., help="Scene cloud (PCD, PLY or depth-image folder)."),
    templates: Path = typer.Option(..., "--templates", help="Folder: <id>.ply or <id>/*.ply."),
    out: Path = typer.Option(None, "-o", "--out", help="Write the detections as JSON here."),
    seed: int = SeedOpt,
    as_json: bool = JsonOpt,
) -> None:
    """Find known objects in a scene; exit 1 when none is found.

    Each detection prints its confidence (both ways: the template's visible points the scene
    explains, the scene's points where the template lies it explains), its centre in the
    scene's frame and its rotation (Eq. 15 angles); --json adds the 4x4 transform."""
    import numpy as np

    from domains.files import write_atomic
    from perception.recognition import Recognizer
    from perception.state import euler_deg

    check_output_file("--out", out, suffixes=(".json",))
    tpl = _templates(templates)
    info(f"{sum(len(v) for v in tpl.values())} templates of {len(tpl)} objects")
    dets = Recognizer(tpl, seed=seed).find(_read(scene))
    rows = [
        {
            "name": d.name,
            "score": round(d.score, 4),
            "centre_mm": [round(v * 1000.0, 2) for v in d.centre],
            "euler_deg": [round(a, 3) for a in euler_deg(d.transform)],
            "transform": np.round(d.transform, 6).tolist(),
            "template": d.template,
            "fit": round(d.fit, 4),
            "back": round(d.back, 4),
            "inlier_rmse_mm": round(d.inlier_rmse * 1000.0, 3),
        }
        for d in dets
    ]
    payload = {"scene": str(scene), "detections": rows}
    if out is not None:
        import json

        write_atomic(out, json.dumps(payload, indent=2) + "\n")
    if as_json:
        emit_json(payload)
    else:
        if not rows:
            stdout.print("no object found", markup=False)
        for r in rows:
            c, e = r["centre_mm"], r["euler_deg"]
            stdout.print(
                f"{r['name']}\tconfidence {r['score']:.3f}\tcentre {c[0]:.1f} {c[1]:.1f} {c[2]:.1f} mm"
                f"\trotation psi theta phi {e[0]:.1f} {e[1]:.1f} {e[2]:.1f} deg",
                markup=False,
            )
    if not rows:
        raise typer.Exit(EXIT_NEGATIVE)

@guard
def register_cmd(
    source: Path = typer.Argument(..., help="Source cloud (moved onto the target)."),
    target: Path = typer.Argument(..., help="Target cloud."),
    voxel: float = typer.Option(None, "--voxel", help="Working resolution in metres (default: from the data)."),
    out: Path = typer.Option(None, "-o", "--out", help="Write the 4x4 transform here (JSON)."),
    seed: int = SeedOpt,
    as_json: bool = JsonOpt,
) -> None:
    """Register SOURCE onto TARGET with no initial guess; exit 1 without a confident alignment."""
    import numpy as np

    from domains.files import write_atomic
    from perception.registration import register as reg
    from perception.state import euler_deg

    if voxel is not None and not voxel > 0:
        raise InputError(f"--voxel must be a positive length in metres; got {voxel}")
    check_output_file("--out", out, suffixes=(".json",))
    r = reg(_read(source), _read(target), voxel=voxel, seed=seed)
    t = r.transform
    payload = {
        "transform": np.round(t, 9).tolist(),
        "fitness": round(r.fitness, 6),
        "inlier_rmse_mm": round(r.inlier_rmse * 1000.0, 4) if np.isfinite(r.inlier_rmse) else None,
        "translation_mm": np.round(t[:3, 3] * 1000.0, 3).tolist(),
        "euler_deg": [round(a, 3) for a in euler_deg(t)],
        "voxel_mm": round(r.voxel * 1000.0, 3),
        "confident": r.confident,
        "score": round(r.score, 6),
        "ambiguous": r.ambiguous,
        "alternatives": [
            {"transform": np.round(a.transform, 9).tolist(), "score": round(a.score, 6)} for a in r.alternatives
        ],
    }
    if out is not None:
        import json

        write_atomic(out, json.dumps(payload, indent=2) + "\n")
    if as_json:
        emit_json(payload)
    else:
        _print_registration(r, payload)
    if not r.confident:
        raise typer.Exit(EXIT_NEGATIVE)


def _print_registration(r: Any, payload: dict[str, Any]) -> None:
    """`pad register`'s plain output: the transform, its fit, D and the Eq. 15 angles, doubts."""
    for row in r.transform:
        stdout.print("  ".join(f"{v: .6f}" for v in row), markup=False)
    stdout.print(f"fitness {r.fitness:.4f}   inlier RMSE {r.inlier_rmse * 1000.0:.3f} mm", markup=False)
    d, e = payload["translation_mm"], payload["euler_deg"]
    stdout.print(
        f"D = ({d[0]:.2f}, {d[1]:.2f}, {d[2]:.2f}) mm   psi theta phi = ({e[0]:.2f}, {e[1]:.2f}, {e[2]:.2f}) deg",
        markup=False,
    )
    if r.ambiguous:
        a = r.alternatives[0]
        stdout.print(
            f"ambiguous: another pose explains the data nearly as well (score {a.score:.4f} vs {r.score:.4f})",
            markup=False,
        )
    if not r.confident:
        stdout.print("no confident alignment", markup=False)


def register(app: typer.Typer) -> None:
    """Add this area's commands to `app`."""
    app.command("recognize")(recognize_cmd)
    app.command("register")(register_cmd)
