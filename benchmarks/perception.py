"""Perception on real scans: PAD against the plain open3d tutorial pipeline, same inputs, same run.

Three suites on the reference data (`--reference`, default $PAD_REFERENCE):
  registration   the partial-view protocol (perception.realscans): every mOSD object of at least
                 3000 points (boxes, cylinders) and the YCB mustard bottle as the model; the
                 target is it cut by a random plane to 55 %, 0.4 % noise, 10 % clutter, a random
                 pose; success = rotation < 2 deg and translation < 2 % of the model's size.
  false          every catalogue template (the fused `pad scan` models at 4 and at 8 views)
                 against every real scene (12 mOSD Kinect scenes, the PCL stereo mug scene: none
                 holds a catalogue object) and against noise clouds: every detection is false.
  recall         a labelled object's points in one mOSD scene as the template, found in the other
                 scenes where the same object stands (found / present); and four boxes, moved
                 away, found back in their own cluttered scene (pose within 3 deg and 1 cm).
The tutorial pipeline (open3d's global registration example: voxel downsampling, FPFH, RANSAC
on feature matching, point-to-plane ICP) gets PAD's voxel choice; as a recogniser it registers
every template onto the scene and reports those with a fitness of at least 0.5 (in the false-detection suite only with --tutorial-false: a small template at its
voxel on a whole Kinect scene or a 30 cm noise cube costs it 10-15 s of CPU, 1-2 min per scene).
Usage: .venv/bin/python benchmarks/perception.py [--suite all|registration|false|recall]
       [--rounds N] [--templates DIR] [--tutorial-false]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path: put the repository root there.
sys.path[:1] = [str(Path(__file__).resolve().parents[1])]

import numpy as np  # noqa: E402
import open3d as o3d  # noqa: E402

o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)  # "too few correspondences"
from scipy.spatial import cKDTree  # noqa: E402

from domains.se3 import rotation_angle  # noqa: E402
from perception import realscans  # noqa: E402
from perception.io import read_cloud, write_cloud  # noqa: E402
from perception.recognition import Recognizer  # noqa: E402
from perception.registration import choose_voxel, register  # noqa: E402

CATALOGUE = ("baseboard", "bolt", "nut", "screw", "hammer", "screwdriver", "wrench", "saw", "g-clamp",
             "drill", "wood-planer")
#: A tutorial "detection": a template registered with at least this fitness.
TUTORIAL_FITNESS = 0.5


def tutorial(src: np.ndarray, tgt: np.ndarray, voxel: float, seed: int) -> tuple[np.ndarray, float]:
    """open3d's global registration tutorial, unchanged but for the voxel: (transform, fitness)."""
    reg = o3d.pipelines.registration
    o3d.utility.random.seed(seed)

    def prep(p: np.ndarray) -> tuple[o3d.geometry.PointCloud, reg.Feature]:
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(p)).voxel_down_sample(voxel)
        pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=voxel * 2, max_nn=30))
        f = reg.compute_fpfh_feature(  # type: ignore[call-arg]
            pcd, o3d.geometry.KDTreeSearchParamHybrid(radius=voxel * 5, max_nn=100)
        )
        return pcd, f

    (s, fs), (t, ft) = prep(src), prep(tgt)
    d = voxel * 1.5
    res = reg.registration_ransac_based_on_feature_matching(
        s, t, fs, ft, True, d, reg.TransformationEstimationPointToPoint(False), 3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(d)],
        reg.RANSACConvergenceCriteria(100000, 0.999),
    )
    icp = reg.registration_icp(s, t, voxel * 0.4, res.transformation, reg.TransformationEstimationPointToPlane())
    return np.asarray(icp.transformation), float(icp.fitness)


def _finite(cloud: np.ndarray) -> np.ndarray:
    xyz = cloud.reshape(-1, cloud.shape[-1])[:, :3]
    return np.ascontiguousarray(xyz[np.isfinite(xyz).all(axis=1)])


# ----------------------------------------------------------------------------- registration


def registration_suite(reference: Path, rounds: int) -> None:
    scenes = realscans.mosd_scenes(reference / "pointclouds" / "mOSD")
    models = realscans.registration_models(scenes)
    mesh = o3d.io.read_triangle_mesh(str(reference / "meshes" / "YcbMustardBottle" / "textured_simple_reoriented.obj"))
    o3d.utility.random.seed(0)
    models.append(("ycb-mustard", np.asarray(mesh.sample_points_uniformly(20000).points)))
    cases = realscans.registration_cases(models, rounds * len(models))
    register(cases[0].model, cases[0].target, seed=0)  # warm-up, both pipelines
    tutorial(cases[0].model[:, :3], cases[0].target[:, :3], 0.01, 0)
    rows = {"pad": [], "tutorial": []}  # type: dict[str, list[tuple[str, bool, float]]]
    for c in cases:
        voxel = choose_voxel(c.model[:, :3], c.target[:, :3])  # outside the tutorial's timing
        t0 = time.perf_counter()
        res = register(c.model, c.target, seed=c.seed)
        t_pad = time.perf_counter() - t0
        t0 = time.perf_counter()
        t_tut, _ = tutorial(c.model[:, :3], c.target[:, :3], voxel, c.seed)
        t_tut_s = time.perf_counter() - t0
        kind = "ycb" if c.name.startswith("ycb") else "mosd"
        for name, t, dt in (("pad", res.transform, t_pad), ("tutorial", t_tut, t_tut_s)):
            rows[name].append((kind, realscans.success(t, c), dt))
        e = realscans.pose_errors(res.transform, c)
        flag = " ambiguous" if res.ambiguous else ""
        print(f"  {c.name} seed {c.seed}: PAD {e[0]:.2f} deg {e[1] * 100:.2f} % {t_pad:.2f} s{flag}; "
              f"tutorial {'ok' if rows['tutorial'][-1][1] else 'fail'} {t_tut_s:.2f} s", flush=True)
    pad_t, tut_t = sum(r[2] for r in rows["pad"]), sum(r[2] for r in rows["tutorial"])
    print("\n| pipeline | cases | success (2 deg, 2 % of size) | mOSD objects | YCB scan | mean time (s) |")
    print("|---|---|---|---|---|---|")
    for name, rs in rows.items():
        ok = sum(r[1] for r in rs)
        mosd = [r for r in rs if r[0] == "mosd"]
        ycb = [r for r in rs if r[0] == "ycb"]
        print(f"| {name} | {len(rs)} | {ok}/{len(rs)} | {sum(r[1] for r in mosd)}/{len(mosd)} | "
              f"{sum(r[1] for r in ycb)}/{len(ycb)} | {np.mean([r[2] for r in rs]):.3f} |")
    print(f"\nPAD / tutorial time, same process: {pad_t / tut_t:.2f}")


# ----------------------------------------------------------------------------- false detections


def catalogue_templates(views: int, folder: Path) -> dict[str, list[np.ndarray]]:
    """The catalogue's fused turntable models at `views` views (as `pad scan` writes them),
    made once into `folder` and read from there afterwards."""
    from domains.catalogue import load_catalogue
    from perception.meshes import object_mesh, resting_pose
    from perception.sim.camera import Body
    from perception.sim.demonstration import shininess
    from perception.sim.turntable import Turntable, scan_model

    folder.mkdir(parents=True, exist_ok=True)
    cat = load_catalogue()
    out = {}
    for obj in CATALOGUE:
        path = folder / f"{obj}.ply"
        if not path.exists():
            spec = cat.get(obj)
            body = Body(object_mesh(spec), resting_pose(spec), spec.id, shininess(spec))
            model, _, _ = scan_model(Turntable().scanning(), [body], views, seed=0, refine_icp=True)
            write_cloud(path, model)
        out[obj] = [read_cloud(path)]
    return out


def real_scenes(reference: Path) -> dict[str, np.ndarray]:
    """The real scenes without catalogue objects: the mOSD learning scenes and the stereo scene."""
    paths = sorted((reference / "pointclouds" / "mOSD").glob("learn*.pcd"), key=lambda p: (len(p.stem), p.stem))
    scenes = {p.stem: read_cloud(p) for p in paths}
    scenes["table_scene_mug"] = read_cloud(reference / "pointclouds" / "table_scene_mug_stereo_textured.pcd")
    return scenes


def tutorial_detections(templates: dict[str, list[np.ndarray]], scene: np.ndarray) -> list[str]:
    """The tutorial pipeline as a recogniser: each template registered onto the scene; the names
    of those with a fitness of at least TUTORIAL_FITNESS."""
    pts = _finite(scene)
    found = []
    for name, views in templates.items():
        for tpl in views:
            t = _finite(tpl)
            _, fit = tutorial(t, pts, choose_voxel(t, pts), 0)
            if fit >= TUTORIAL_FITNESS:
                found.append(name)
                break
    return found


def false_suite(reference: Path, template_dir: Path, tutorial_false: bool) -> None:
    scenes = real_scenes(reference)
    noise = realscans.noise_clouds(0)
    table = []
    for views in (4, 8):
        templates = catalogue_templates(views, template_dir / f"views{views}")
        rec = Recognizer(templates, seed=0)
        for suite, group in (("real scenes", scenes), ("noise clouds", noise)):
            pad, tut = 0, None  # type: int, int | None
            t_pad = t_tut = 0.0
            for name, cloud in group.items():
                t0 = time.perf_counter()
                dets = rec.find(cloud)
                t_pad += time.perf_counter() - t0
                pad += len(dets)
                shown = ", ".join(f"{d.name} {d.score:.2f}" for d in dets) or "-"
                tshown = "not run"
                if tutorial_false:
                    t0 = time.perf_counter()
                    tdet = tutorial_detections(templates, cloud)
                    t_tut += time.perf_counter() - t0
                    tut = (tut or 0) + len(tdet)
                    tshown = ", ".join(tdet) or "-"
                print(f"  {views} views, {name}: PAD {shown}; tutorial {tshown}", flush=True)
            table.append((views, suite, len(group), pad, tut, t_pad / len(group), t_tut / len(group)))
    print("\n| templates | scenes | count | PAD false detections | tutorial (fitness >= 0.5) | PAD s / scene | tutorial s / scene |")
    print("|---|---|---|---|---|---|---|")
    for views, suite, n, pad, tut, tp, tt in table:
        tcol = ("not run", "-") if tut is None else (str(tut), f"{tt:.1f}")
        print(f"| `pad scan` {views} views | {suite} | {n} | {pad} | {tcol[0]} | {tp:.1f} | {tcol[1]} |")


# ----------------------------------------------------------------------------- recall


def _lies_on(template: np.ndarray, transform: np.ndarray, obj: np.ndarray) -> bool:
    """Whether at least half the template's points, placed, lie within 1 cm of the object's."""
    moved = template[:, :3] @ transform[:3, :3].T + transform[:3, 3]
    d, _ = cKDTree(obj[:, :3]).query(moved, distance_upper_bound=0.01)
    return float(np.isfinite(d).mean()) >= 0.5


def _right(t: np.ndarray, truth: np.ndarray, centre: np.ndarray) -> tuple[bool, float, float]:
    """(within 3 deg and 1 cm, rotation error deg, error m where `centre` lands) of a pose."""
    err_r = math.degrees(rotation_angle(t[:3, :3].T @ truth[:3, :3]))
    err_t = float(np.linalg.norm(t[:3, :3] @ centre + t[:3, 3] - truth[:3, :3] @ centre - truth[:3, 3]))
    return err_r < 3.0 and err_t < 0.01, err_r, err_t


def recall_suite(reference: Path) -> None:
    scenes = realscans.mosd_scenes(reference / "pointclouds" / "mOSD")
    counts = {"pad": [0, 0], "tutorial": [0, 0]}
    for group, members in realscans.MOSD_SAME_OBJECTS.items():
        for a in members:
            sa, la = a.split(":")
            tpl = scenes[sa].object(int(la)).points
            rec = Recognizer({group: [tpl]}, seed=0)
            for b in members:
                if b == a:
                    continue
                sb, lb = b.split(":")
                scene, obj = scenes[sb], scenes[sb].object(int(lb)).points
                pad = any(_lies_on(tpl, d.transform, obj) for d in rec.find(scene.points))
                t, fit = tutorial(tpl[:, :3], scene.points[:, :3], choose_voxel(tpl[:, :3], scene.points[:, :3]), 0)
                tut = fit >= TUTORIAL_FITNESS and _lies_on(tpl, t, obj)
                for name, hit in (("pad", pad), ("tutorial", tut)):
                    counts[name][0] += hit
                    counts[name][1] += 1
                print(f"  {group} {a} -> {b}: PAD {'found' if pad else 'missed'}, tutorial {'found' if tut else 'missed'}", flush=True)
    boxes = {"pad": 0, "tutorial": 0}
    for k, (name, label) in enumerate(realscans.MOSD_BOXES):
        scene = scenes[name]
        tpl, truth = realscans.box_case(scene, label, k)
        centre = tpl[:, :3].mean(axis=0)

        dets = Recognizer({"box": [tpl]}, seed=0).find(scene.points)
        pad_ok, er, et = _right(dets[0].transform, truth, centre) if dets else (False, math.nan, math.nan)
        t, fit = tutorial(tpl[:, :3], scene.points[:, :3], choose_voxel(tpl[:, :3], scene.points[:, :3]), 0)
        tut_ok = fit >= TUTORIAL_FITNESS and _right(t, truth, centre)[0]
        boxes["pad"] += pad_ok
        boxes["tutorial"] += tut_ok
        print(f"  box {name}:{label}: PAD {'right' if pad_ok else 'wrong'} ({er:.2f} deg, {et * 1000:.1f} mm), "
              f"tutorial {'right' if tut_ok else 'wrong'}", flush=True)
    print("\n| pipeline | same object in other mOSD scenes (found / present) | box in its cluttered scene (3 deg, 1 cm) |")
    print("|---|---|---|")
    for name in ("pad", "tutorial"):
        print(f"| {name} | {counts[name][0]}/{counts[name][1]} | {boxes[name]}/{len(realscans.MOSD_BOXES)} |")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--suite", choices=("all", "registration", "false", "recall"), default="all")
    ap.add_argument("--rounds", type=int, default=1, help="registration cases per model (seeds)")
    env_ref = os.environ.get("PAD_REFERENCE")
    ap.add_argument("--reference", type=Path, default=Path(env_ref) if env_ref else None,
                    help="the reference data folder (default: $PAD_REFERENCE)")
    ap.add_argument("--tutorial-false", action="store_true",
                    help="run the tutorial recogniser in the false-detection suite (slow: 1-2 min CPU per scene)")
    ap.add_argument("--templates", type=Path, default=Path(tempfile.gettempdir()) / "pad-benchmark-templates",
                    help="cache of the catalogue templates (made on first use)")
    args = ap.parse_args()
    if args.reference is None or not args.reference.is_dir():
        sys.exit(f"benchmarks/perception.py: error: no reference data at '{args.reference}' (give --reference or set PAD_REFERENCE)")
    if args.suite in ("all", "registration"):
        print("## registration of real partial views\n", flush=True)
        registration_suite(args.reference, args.rounds)
    if args.suite in ("all", "false"):
        print("\n## false detections\n", flush=True)
        false_suite(args.reference, args.templates, args.tutorial_false)
    if args.suite in ("all", "recall"):
        print("\n## recall on real objects\n", flush=True)
        recall_suite(args.reference)


if __name__ == "__main__":
    main()
