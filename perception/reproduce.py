"""Paper Tables 1 and 5 (and the states of Eq. 18-23) on the simulated PAD rig.

TABLE1: object recognition accuracy, per object, over random poses and turntable viewpoints,
plain / with minor occlusion / in clutter with look-alike red blocks. TABLE5: the six-step
scenario of Table 4: turntable models of the parts and of each assembled part, state
estimation per step, registration RMS and state errors vs ground truth. STATES: the
estimated states next to the paper's Eq. 18-23.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from domains.reproduce import Table

PAPER_TABLE1 = {
    "saw": 0.92, "g-clamp": 0.93, "drill": 0.95, "wood-planer": 0.92, "hammer": 0.97,
    "screwdriver": 0.87, "wrench": 0.88, "bolt": 0.85, "screw": 0.86, "nut": 0.87,
    "baseboard": 0.89,
}
PAPER_TABLE5_RMS_MM = [1.280, 1.662, 1.862, 1.7014, 1.9014, 2.4624]
#: Paper Eq. 18-23: estimated states (Dx, Dy, Dz mm, psi, theta, phi deg).
PAPER_STATES = [
    [43.2, 1.7, -2.8, 0.50, 0.12, 1.01],
    [44.1, 3.5, -35.9, 0.95, -0.74, 1.41],
    [43.5, -4.1, -33.2, 2.21, 1.36, 31.47],
    [-42.7, 2.2, -2.8, 3.65, 2.74, 4.21],
    [-46.2, -1.0, 0.9, 4.39, 4.26, 5.12],
    [-45.2, 5.2, -51.2, 3.88, 3.54, 7.26],
]
#: Table 4: (reference, part, action); ground truth from the catalogue's comments (board frame).
STEPS = [
    ("baseboard", "bolt", "inserting", (0.043, 0.0, 0.0, 0.0)),
    ("baseboard", "bolt", "hammering", (0.043, 0.0, -0.034, 0.0)),
    ("baseboard", "bolt", "wrenching", (0.043, 0.0, -0.034, 30.0)),
    ("cp3", "nut", "aligning", (-0.045, 0.0, 0.0, 0.0)),
    ("cp4", "screw", "inserting", (-0.045, 0.0, 0.0, 0.0)),
    ("cp4", "screw", "screwing", (-0.045, 0.0, -0.051, 0.0)),
]
N_VIEWS = 8
#: Fuse turntable views by their known angles only (see docs/perception.md: the per-view ICP
#: refinement drifts a few degrees about the axis of small, nearly symmetric parts).
REFINE_VIEWS = False


@dataclass(frozen=True)
class Trial:
    """One picklable trial: which table, its index and its own seed, plus parameters."""

    table: str
    index: int
    seed: int
    obj: str = ""
    condition: str = "plain"


def _pose(x: float, y: float, z: float, yaw_deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    t = np.eye(4)
    t[:2, :2] = [[c, -s], [s, c]]
    t[:3, 3] = [x, y, z]
    return t


def _seeds(seed: int, n: int) -> list[int]:
    return [int(s) for s in np.random.default_rng(seed).integers(0, 2**31 - 1, size=n)]


# ----------------------------------------------------------------------------- Table 5 / states


def _t5_trials(quick: bool, seed: int) -> list[Trial]:
    n = 1 if quick else 10
    return [Trial("table5", i, s) for i, s in enumerate(_seeds(seed, n))]


def _scan(objects: list[tuple[str, np.ndarray]], seed: int) -> np.ndarray:
    """Fused turntable model (N,6) in the turntable frame of objects placed at T_top_obj."""
    from domains.catalogue import load_catalogue
    from perception.meshes import object_mesh
    from perception.sim.camera import Body
    from perception.sim.turntable import Turntable, scan_model

    cat = load_catalogue()
    bodies = [Body(object_mesh(cat.get(o)), t, o) for o, t in objects]
    model, _, _ = scan_model(Turntable().scanning(), bodies, N_VIEWS, seed=seed, refine_icp=REFINE_VIEWS)
    return model


def run_table5(spec: Trial) -> dict[str, Any]:
    """One repetition of the six-step scenario: state estimate, RMS and errors per step."""
    from domains.catalogue import load_catalogue
    from domains.state import AssemblyState
    from domains.vocabulary import THREAD_ACTIONS
    from perception.meshes import resting_pose
    from perception.state import estimate_state, euler_deg

    cat = load_catalogue()
    rng = np.random.default_rng(spec.seed)
    seeds = iter(_seeds(spec.seed, 32))
    # Parts are scanned alone, each in its resting pose with a random turn about the axis.
    rest = {o: resting_pose(cat.get(o)) @ _pose(0, 0, 0, float(rng.uniform(0, 360)))
            for o in ("baseboard", "bolt", "nut", "screw")}
    models = {o: _scan([(o, t)], next(seeds)) for o, t in rest.items()}
    frames = dict(rest)
    truth_in_board: dict[str, np.ndarray] = {}
    previous: dict[str, np.ndarray] = {}
    steps = []
    board_rest = resting_pose(cat.get("baseboard")) @ _pose(0, 0, 0, float(rng.uniform(0, 360)))
    for i, (ref, part, action, (x, y, z, yaw)) in enumerate(STEPS, start=1):
        truth = _pose(x, y, z, yaw)
        truth_in_board[part] = truth
        scene = [("baseboard", board_rest)] + [(p, board_rest @ t) for p, t in truth_in_board.items()]
        assembled = _scan(scene, next(seeds))
        if ref == "baseboard":
            ref_model, ref_frame = models["baseboard"], frames["baseboard"]
        else:  # a composite: its model from the earlier step, its frame the board's
            ref_model, ref_frame = models[ref], frames[ref]
        sym = cat.get(part).symmetry
        est = estimate_state(
            models[part], ref_model, assembled,
            previous=previous.get(part), symmetry=None if sym.is_none else sym,
            part_frame=frames[part], reference_frame=ref_frame, seed=spec.seed + i,
            thread_pitch=cat.get(part).thread_pitch if action in THREAD_ACTIONS else None,
        )
        previous[part] = est.matrix
        models[f"cp{i}"], frames[f"cp{i}"] = assembled, board_rest
        trans_err, rot_err = AssemblyState.from_matrix(est.matrix).error_to(truth, sym)
        steps.append({
            "step": i, "action": action, "part": part, "reference": ref,
            "rms_mm": est.rms_m * 1000.0, "fitness": est.fitness,
            "translation_mm": list(est.translation_mm), "euler_deg": list(est.euler_deg),
            "truth_translation_mm": [x * 1000.0, y * 1000.0, z * 1000.0],
            "truth_euler_deg": list(euler_deg(truth)),
            "translation_error_mm": trans_err,
            "rotation_error_deg": rot_err,
        })
    return {"index": spec.index, "seed": spec.seed, "steps": steps}


def _t5_summary(results: list[dict[str, Any]]) -> dict[str, Any]:
    rows = []
    lines = [
        "| step | action | RMS (mm) ours | RMS (mm) paper | trans. err (mm) mean / max | rot. err (deg) mean / max | within 3 mm & 3 deg |",
        "|---|---|---|---|---|---|---|",
    ]
    for k in range(len(STEPS)):
        per = [r["steps"][k] for r in results]
        rms = float(np.mean([p["rms_mm"] for p in per]))
        te = [p["translation_error_mm"] for p in per]
        re = [p["rotation_error_deg"] for p in per]
        ok = sum(1 for a, b in zip(te, re, strict=True) if a <= 3.0 and b <= 3.0)
        rows.append({"step": k + 1, "action": STEPS[k][2], "rms_mm": rms,
                     "paper_rms_mm": PAPER_TABLE5_RMS_MM[k],
                     "translation_error_mm_mean": float(np.mean(te)), "translation_error_mm_max": float(np.max(te)),
                     "rotation_error_deg_mean": float(np.mean(re)), "rotation_error_deg_max": float(np.max(re)),
                     "within_target": ok, "repetitions": len(per)})
        lines.append(
            f"| {k + 1} | {STEPS[k][2]} | {rms:.3f} | {PAPER_TABLE5_RMS_MM[k]:.4g} | "
            f"{np.mean(te):.2f} / {np.max(te):.2f} | {np.mean(re):.2f} / {np.max(re):.2f} | {ok}/{len(per)} |"
        )
    return {"rows": rows, "markdown": "\n".join(lines)}


def _states_summary(results: list[dict[str, Any]]) -> dict[str, Any]:
    lines = [
        "| state | truth (Dx Dy Dz mm, psi theta phi deg) | ours (mean over repetitions) | paper |",
        "|---|---|---|---|",
    ]
    rows = []
    for k in range(len(STEPS)):
        per = [r["steps"][k] for r in results]
        mean = np.mean([p["translation_mm"] + p["euler_deg"] for p in per], axis=0)
        truth = per[0]["truth_translation_mm"] + per[0]["truth_euler_deg"]
        rows.append({"state": f"S{k + 1}", "ours": mean.tolist(), "truth": truth, "paper": PAPER_STATES[k]})
        fmt = lambda v: "{" + ", ".join(f"{a:.1f}" for a in v[:3]) + "; " + ", ".join(f"{a:.2f}" for a in v[3:]) + "}"  # noqa: E731
        lines.append(f"| S{k + 1} | {fmt(truth)} | {fmt(mean)} | {fmt(PAPER_STATES[k])} |")
    return {"rows": rows, "markdown": "\n".join(lines)}


def _paired_bars(
    path: Path, labels: list[str], ours: list[float], paper: list[float], *, paper_label: str,
    ylabel: str, rotation: int, width: float, ylim: tuple[float, float] | None = None,
) -> list[Path]:
    """A PNG of our figures next to the paper's, one pair of bars per label."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = np.arange(len(labels))
    fig, ax = plt.subplots(figsize=(width, 3.5))
    ax.bar(x - 0.2, ours, 0.4, label="ours")
    ax.bar(x + 0.2, paper, 0.4, label=paper_label)
    ax.set_xticks(x, labels, rotation=rotation)
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.set_ylabel(ylabel)
    ax.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=2, frameon=False)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [path]


def _t5_plot(summary: dict[str, Any], out: Path) -> list[Path]:
    rows = summary["rows"]
    return _paired_bars(
        out / "table5_rms.png", [f"{r['step']} {r['action']}" for r in rows],
        [r["rms_mm"] for r in rows], [r["paper_rms_mm"] for r in rows],
        paper_label="paper Table 5", ylabel="registration RMS (mm)", rotation=20, width=7,
    )


def _states_plot(summary: dict[str, Any], out: Path) -> list[Path]:
    """One panel per state component (Dx, Dy, Dz mm; psi, theta, phi deg): ours, truth, paper per state."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = summary["rows"]
    labels = [r["state"] for r in rows]
    names = ["Dx (mm)", "Dy (mm)", "Dz (mm)", "psi (deg)", "theta (deg)", "phi (deg)"]
    x = np.arange(len(rows))
    fig, axes = plt.subplots(2, 3, figsize=(11, 5.5))
    for k, ax in enumerate(axes.ravel()):
        for off, key, lab in ((-0.27, "ours", "ours (mean)"), (0.0, "truth", "truth"), (0.27, "paper", "paper Eq. 18-23")):
            ax.bar(x + off, [r[key][k] for r in rows], 0.27, label=lab)
        ax.set_xticks(x, labels)
        ax.set_title(names[k], fontsize=9)
        ax.axhline(0.0, color="k", linewidth=0.5)
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    path = out / "states.png"
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return [path]


# ----------------------------------------------------------------------------- Table 1

CONDITIONS = ("plain", "occlusion", "clutter")


def _t1_trials(quick: bool, seed: int) -> list[Trial]:
    per = 1 if quick else 100
    objs = list(PAPER_TABLE1)
    specs: list[Trial] = []
    rng = np.random.default_rng(seed)
    for i, o in enumerate(objs):
        for k in range(per):
            cond = CONDITIONS[(i + k) % 3]
            specs.append(Trial("table1", len(specs), int(rng.integers(0, 2**31 - 1)), o, cond))
    if quick:  # two more scenes with the look-alike red blocks
        for o in ("bolt", "baseboard"):
            specs.append(Trial("table1", len(specs), int(rng.integers(0, 2**31 - 1)), o, "clutter"))
    return specs


@functools.lru_cache(maxsize=2)
def _templates(seed: int = 12345) -> dict[str, list[np.ndarray]]:
    """Per object, its catalogue number of turntable views (camera frame) as templates."""
    from domains.catalogue import load_catalogue
    from perception.meshes import object_mesh, resting_pose
    from perception.sim.camera import Body
    from perception.sim.turntable import Turntable, object_views

    cat = load_catalogue()
    tt = Turntable()
    out: dict[str, list[np.ndarray]] = {}
    for o in PAPER_TABLE1:
        spec = cat.get(o)
        n = int(getattr(spec, "templates", 4) or 4)
        frames, angles = tt.scan([Body(object_mesh(spec), resting_pose(spec), o)], n, seed=seed)
        out[o] = [v for v in object_views(tt, frames, angles) if len(v) >= 30]
    return out


@functools.lru_cache(maxsize=1)
def _recognizer() -> Any:
    """One recogniser of the Table 1 templates per process (building it takes about a second)."""
    from perception.recognition import Recognizer

    return Recognizer(_templates(), seed=0)


def _red_block(size: tuple[float, float, float]) -> Any:
    import open3d as o3d

    m = o3d.geometry.TriangleMesh.create_box(*size)
    m.translate((-size[0] / 2, -size[1] / 2, 0.0))
    m.paint_uniform_color((0.78, 0.10, 0.10))
    return m


def _footprint(body: Any, step: float = 0.005) -> np.ndarray:
    """(N, 2) horizontal positions (m, turntable frame) covering the body's mesh surface.

    Vertices and points along every triangle's edges at most `step` apart: a box-built mesh
    has vertices only at its corners, and a block placed "clear" of those stood inside the
    middle of a saw's blade.
    """
    v = np.asarray(body.mesh.vertices) @ body.T_world_body[:3, :3].T + body.T_world_body[:3, 3]
    tri = np.asarray(body.mesh.triangles)
    a, b = np.concatenate([tri[:, [0, 1, 2]], tri[:, [1, 2, 0]]], axis=1).reshape(-1, 2).T
    length = np.linalg.norm(v[b, :2] - v[a, :2], axis=1)
    pieces = np.ceil(length / step).astype(int)  # per edge: into how many parts it is cut
    pts = [v[:, :2]]
    for n in np.unique(pieces):
        if n > 1:
            sel = pieces == n
            f = np.arange(1, n)[None, :, None] / n
            pts.append((v[a[sel], None, :2] * (1 - f) + v[b[sel], None, :2] * f).reshape(-1, 2))
    return np.asarray(np.vstack(pts))


def _footprint_radius(body: Any) -> float:
    """Largest horizontal distance (m) of the body's mesh from its frame's vertical axis."""
    return float(np.linalg.norm(_footprint(body), axis=1).max())


#: Where on the turntable (radius 0.16 m) a distractor's centre may stand.
TABLE1_REACH_M = 0.14


def _clear_spot(foot: np.ndarray, angle_deg: float, radius: float, start: float) -> tuple[float, float]:
    """(x, y) on the turntable for a thing of `radius` 1 cm clear of `foot`, near `angle_deg`.

    Out from `start` along the angle, then (when the turntable ends first) at angles 10 deg
    further round; the last spot tried when none is clear (a long saw leaves little room).
    """
    spot = (0.0, 0.0)
    for turn in range(36):
        a = math.radians(angle_deg + 10.0 * turn)
        for d in np.arange(start, TABLE1_REACH_M + 1e-9, 0.005):
            spot = (float(d * math.cos(a)), float(d * math.sin(a)))
            if float(np.linalg.norm(foot - spot, axis=1).min()) > radius + 0.01:
                return spot
    return spot


def run_table1(spec: Trial) -> dict[str, Any]:
    """One recognition trial: the object at a random pose and viewpoint; what was found."""
    from domains.catalogue import load_catalogue
    from perception.meshes import object_mesh, resting_pose
    from perception.sim.camera import Body
    from perception.sim.turntable import Turntable

    cat = load_catalogue()
    rng = np.random.default_rng(spec.seed)
    tt = Turntable()
    target = cat.get(spec.obj)
    yaw = float(rng.uniform(0, 360))
    off = rng.uniform(-0.03, 0.03, size=2)
    bodies = [Body(object_mesh(target), _pose(off[0], off[1], 0, yaw) @ resting_pose(target), spec.obj)]
    # Other things stand clear of the object (1 cm beyond its footprint), never inside it.
    foot = _footprint(bodies[0])
    occluder = "nut" if spec.obj != "nut" else "bolt"
    if spec.condition == "occlusion":  # another part partly in front of it
        other = cat.get(occluder)
        r_o = _footprint_radius(Body(object_mesh(other), resting_pose(other), "occluder"))
        x, y = _clear_spot(foot, -90.0, r_o, 0.09)
        bodies.append(Body(object_mesh(other), _pose(x, y, 0, float(rng.uniform(0, 360))) @ resting_pose(other), "occluder"))
    if spec.condition == "clutter":  # the look-alike red blocks of Fig. 14
        for k, size in enumerate(((0.08, 0.06, 0.045), (0.06, 0.06, 0.03))):
            x, y = _clear_spot(foot, yaw + 120 + 120 * k, 0.5 * math.hypot(size[0], size[1]), 0.11)
            bodies.append(Body(_red_block(size), _pose(x, y, 0, float(rng.uniform(0, 360))), f"block{k}"))
            foot = np.vstack([foot, _footprint(bodies[-1])])  # the next block stands clear of it too
    angle = float(rng.uniform(0, 2 * math.pi))
    frame = tt.view(bodies, angle, seed=spec.seed)
    rec = _recognizer()
    # The whole camera-frame cloud: the recogniser removes desk and turntable itself, and
    # uses what lies behind the objects for its free-space check.
    cloud = frame.cloud()
    dets = rec.find(cloud)
    names = [d.name for d in dets]
    # Which body each detection lies on: most of its template points, placed by it, fall on
    # pixels the renderer drew of that body (ground-truth association, as IoU in benchmarks).
    on = _bodies_under(dets, cloud, frame.labels)
    # Correct: the target is reported on the target, and nothing else is reported on it.
    on_target = [d.name for d, b in zip(dets, on, strict=True) if b == 0]
    correct = spec.obj in on_target and all(n == spec.obj for n in on_target)
    # Which object each body is (the red blocks are none): a detection is a true one when it
    # lies on a body of its own object that no better detection of it lies on already; any
    # other is false (a distractor taken for an object, a second instance on one body).
    truth = [spec.obj, *(occluder if bd.name == "occluder" else None for bd in bodies[1:])]
    false_pos = _false_detections(names, on, truth)
    # A board reported anywhere but on the board itself is a distractor misclassified as it.
    board_fp = "baseboard" in false_pos
    return {"index": spec.index, "object": spec.obj, "condition": spec.condition,
            "found": names[:4], "scores": [round(d.score, 3) for d in dets[:4]],
            "on_target": on_target, "correct": correct, "board_false_positive": board_fp, "false_positives": false_pos}


def _false_detections(names: list[str], on: list[int], truth: list[str | None]) -> list[str]:
    """Names of the false detections, in the order given.

    names: detected object per detection, best first; on: the body each lies on (-1: none);
    truth: the object each body is (None: a distractor). A detection is true when it lies on a
    body of its own object that no earlier (better) detection of it took already.
    """
    taken: set[int] = set()
    out = []
    for name, b in zip(names, on, strict=True):
        if b >= 0 and truth[b] == name and b not in taken:
            taken.add(b)
        else:
            out.append(name)
    return out


def _bodies_under(dets: list[Any], cloud: np.ndarray, labels: np.ndarray, radius: float = 0.01) -> list[int]:
    """Per detection, the index of the rendered body most of its placed template lies on (-1: none).

    cloud: the frame's organized (H, W, 6) cloud; labels: its (H, W) body index per pixel.
    """
    from scipy.spatial import cKDTree

    cloud = cloud.reshape(-1, 6)
    labels = labels.reshape(-1)
    ok = np.isfinite(cloud[:, 2])
    tree = cKDTree(cloud[ok, :3])
    labels = labels[ok]
    templates = _templates()
    out = []
    for d in dets:
        pts = np.asarray(templates[d.name][d.template])[:, :3]
        moved = pts @ d.transform[:3, :3].T + d.transform[:3, 3]
        dist, nn = tree.query(moved, k=1, distance_upper_bound=radius)
        lab = labels[nn[np.isfinite(dist)]]
        lab = lab[lab >= 0]
        votes = np.bincount(lab) if len(lab) else np.zeros(1, dtype=np.int64)
        best = int(np.argmax(votes))
        out.append(best if votes[best] >= 0.5 * len(moved) else -1)
    return out


def _t1_summary(results: list[dict[str, Any]]) -> dict[str, Any]:
    lines = ["| object | trials | accuracy ours | accuracy paper |", "|---|---|---|---|"]
    rows = []
    for o, paper in PAPER_TABLE1.items():
        rs = [r for r in results if r["object"] == o]
        acc = float(np.mean([r["correct"] for r in rs])) if rs else float("nan")
        rows.append({"object": o, "trials": len(rs), "accuracy": acc, "paper": paper})
        lines.append(f"| {o} | {len(rs)} | {acc:.2f} | {paper:.2f} |")
    fps = sum(r["board_false_positive"] for r in results)
    other = sum(len(r.get("false_positives", [])) for r in results)
    by_cond = {c: float(np.mean([r["correct"] for r in results if r.get("condition") == c]))
               for c in CONDITIONS if any(r.get("condition") == c for r in results)}
    lines.append("\nAccuracy per condition: " + ", ".join(f"{c} {a:.2f}" for c, a in by_cond.items()))
    lines.append(f"Distractors (red blocks or other parts) reported as the board: {fps}")
    lines.append(f"Detections not on a body of their object (any name; red blocks, second instances): {other}")
    return {"rows": rows, "board_false_positives": fps, "other_false_positives": other,
            "by_condition": by_cond, "markdown": "\n".join(lines)}


def _t1_plot(summary: dict[str, Any], out: Path) -> list[Path]:
    rows = summary["rows"]
    return _paired_bars(
        out / "table1_accuracy.png", [r["object"] for r in rows],
        [r["accuracy"] for r in rows], [r["paper"] for r in rows],
        paper_label="paper Table 1", ylabel="recognition accuracy", rotation=30, width=9, ylim=(0, 1.05),
    )


TABLE1 = Table("table1", _t1_trials, run_table1, _t1_summary, _t1_plot)
TABLE5 = Table("table5", _t5_trials, run_table5, _t5_summary, _t5_plot)
STATES = Table("states", _t5_trials, run_table5, _states_summary, _states_plot)
