"""Registration and recognition: PAD's pipeline vs the plain open3d tutorial pipeline.

Same inputs, same run: catalogue objects rendered by the simulated Kinect on the turntable
(partial views, sensor noise) registered onto their full sampled model from a random pose.
The tutorial pipeline is open3d's global registration example: voxel downsampling, FPFH,
RANSAC on feature matching (100000 iterations, 0.999 confidence), point-to-plane ICP.
Usage: .venv/bin/python benchmarks/perception_rig.py [--trials N] [--recognition] [--scene FILE]
(The real-scan suites are benchmarks/perception.py.)

--scene FILE: a real scan instead (PCD/PLY/...): pairs of its crops, split along x or y with 40 %
or 60 % of the points shared, one moved to a random pose with 2 mm noise (1 cm, 2 deg).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path and its name would shadow the
# `perception` package: put the repository root there instead.
sys.path[:1] = [str(Path(__file__).resolve().parents[1])]

import numpy as np  # noqa: E402
import open3d as o3d  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

import benchmarks.perception as real_scan_benchmark  # noqa: E402
from domains.catalogue import load_catalogue  # noqa: E402
from perception.meshes import object_mesh, resting_pose  # noqa: E402
from perception.registration import choose_voxel, register  # noqa: E402
from perception.sim.camera import Body  # noqa: E402
from perception.sim.turntable import Turntable, object_views  # noqa: E402

OBJECTS = ("baseboard", "hammer", "wrench", "saw", "drill", "screwdriver")


def tutorial(src: np.ndarray, tgt: np.ndarray, voxel: float, seed: int) -> np.ndarray:
    """open3d's global registration tutorial, unchanged but for the voxel (the real-scan
    benchmark's own run of it): the transform."""
    return real_scan_benchmark.tutorial(src, tgt, voxel, seed)[0]


def registration_cases(trials: int) -> list[tuple[str, int, np.ndarray, np.ndarray, np.ndarray]]:
    """(object, trial, camera-frame view, model target in a random pose, true view->target)."""
    cat = load_catalogue()
    tt = Turntable()
    rng = np.random.default_rng(0)
    cases = []
    for obj in OBJECTS:
        spec = cat.get(obj)
        mesh = object_mesh(spec)
        o3d.utility.random.seed(0)  # open3d's sampling draws from its global generator
        model = np.asarray(mesh.sample_points_uniformly(20000).points)
        for k in range(trials):
            angle = float(rng.uniform(0, 2 * math.pi))
            frame = tt.view([Body(mesh, resting_pose(spec), obj)], angle, seed=k)
            view = object_views(tt, [frame], [angle])[0][:, :3]
            # truth: the view (camera frame) -> model frame
            t_cam_obj = tt.T_cam_top(angle) @ resting_pose(spec)
            t_true = np.linalg.inv(t_cam_obj)
            pose = np.eye(4)
            pose[:3, :3] = Rotation.random(random_state=k + 7).as_matrix()
            cases.append((obj, k, view, model @ pose[:3, :3].T, pose @ t_true))
    return cases


def pose_error(t: np.ndarray, t_true: np.ndarray, at: np.ndarray) -> tuple[float, float]:
    """(translation error in m at the point `at`, rotation error in degrees) of `t` vs `t_true`.

    The translation error is where the source's centroid `at` lands, not where the camera origin
    (about 1 m away) does: otherwise 0.3 deg of rotation alone counts as 5 mm of translation.
    """
    err_t = float(np.linalg.norm((t[:3, :3] - t_true[:3, :3]) @ at + t[:3, 3] - t_true[:3, 3]))
    cos = (np.trace(t[:3, :3].T @ t_true[:3, :3]) - 1) / 2
    return err_t, math.degrees(math.acos(max(-1.0, min(1.0, cos))))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--trials", type=int, default=2, help="trials per object")
    ap.add_argument("--verbose", action="store_true", help="one line per registration")
    ap.add_argument("--recognition", action="store_true", help="also time recognition per scene")
    ap.add_argument("--scene", type=Path, help="a real scan: register pairs of its crops instead")
    args = ap.parse_args()
    if args.scene is not None:
        scene(args.scene, args.trials)
        return
    rows: dict[str, list[tuple[str, float, bool, float, float]]] = {"pad": [], "tutorial": []}
    for obj, k, view, target, t_true in registration_cases(args.trials):
        voxel = choose_voxel(view, target)
        for name in ("pad", "tutorial"):
            t0 = time.perf_counter()
            if name == "pad":
                t = register(view, target, seed=k).transform
            else:
                t = tutorial(view, target, voxel, k)
            dt = time.perf_counter() - t0
            err_t, err_r = pose_error(t, t_true, view[:, :3].mean(axis=0))
            ok = err_t < 0.005 and err_r < 5.0
            rows[name].append((obj, dt, ok, err_t * 1000, err_r))
            if args.verbose:
                print(f"  {obj} #{k} {name}: {dt:.2f} s, {err_t * 1000:.1f} mm, {err_r:.1f} deg")
    print("| pipeline | registrations | success (5 mm, 5 deg) | mean time (s) | median time (s) |")
    print("|---|---|---|---|---|")
    for name, rs in rows.items():
        times = [r[1] for r in rs]
        print(f"| {name} | {len(rs)} | {sum(r[2] for r in rs)}/{len(rs)} | {np.mean(times):.3f} | {np.median(times):.3f} |")
    print("\nper object (pad / tutorial successes):")
    for obj in OBJECTS:
        a = sum(r[2] for r in rows["pad"] if r[0] == obj)
        b = sum(r[2] for r in rows["tutorial"] if r[0] == obj)
        print(f"  {obj}: {a} / {b}")
    if args.recognition:
        recognition(args.trials)


def scene_cases(pts: np.ndarray, trials: int) -> list[tuple[str, int, np.ndarray, np.ndarray, np.ndarray]]:
    """(split, trial, source crop, moved noisy target crop, true source->target) of one scan."""
    cases = []
    for axis in (0, 1):
        for lo_q, hi_q in ((0.3, 0.7), (0.2, 0.8)):
            for k in range(trials):
                rng = np.random.default_rng(100 * axis + 10 * k + int(lo_q * 10))
                t = np.eye(4)
                t[:3, :3] = Rotation.random(random_state=int(rng.integers(10**9))).as_matrix()
                t[:3, 3] = rng.uniform(-0.5, 0.5, 3)
                a = pts[:, axis]
                src, rest = pts[a < np.quantile(a, hi_q)], pts[a > np.quantile(a, lo_q)]
                tgt = rest @ t[:3, :3].T + t[:3, 3] + rng.normal(0, 0.002, rest.shape)
                cases.append((f"{'xy'[axis]} {hi_q - lo_q:.0%}", k, src, tgt, t))
    return cases


def scene(path: Path, trials: int) -> None:
    """PAD and the tutorial (at PAD's voxel) on crop pairs of a real scan."""
    from perception.io import as_points, read_cloud

    pts, _ = as_points(read_cloud(path))
    rows: dict[str, list[tuple[float, bool, float, float]]] = {"pad": [], "tutorial": []}
    for split, k, src, tgt, t_true in scene_cases(pts, trials):
        voxel = choose_voxel(src, tgt)  # given to the tutorial, as in `main`; PAD chooses its own
        for name in ("pad", "tutorial"):
            t0 = time.perf_counter()
            t = register(src, tgt, seed=k).transform if name == "pad" else tutorial(src, tgt, voxel, k)
            dt = time.perf_counter() - t0
            err_t, err_r = pose_error(t, t_true, src.mean(axis=0))
            rows[name].append((dt, err_t < 0.01 and err_r < 2.0, err_t * 1000, err_r))
            print(f"  {split} #{k} {name}: {dt:.2f} s, {err_t * 1000:.1f} mm, {err_r:.2f} deg")
    print(f"\n| pipeline | crop pairs of {path.name} | success (1 cm, 2 deg) | median error of successes (mm) | mean time (s) |")
    print("|---|---|---|---|---|")
    for name, rs in rows.items():
        good = [r[2] for r in rs if r[1]]
        med = f"{np.median(good):.1f}" if good else "-"
        print(f"| {name} | {len(rs)} | {len(good)}/{len(rs)} | {med} | {np.mean([r[0] for r in rs]):.2f} |")


def recognition(trials: int) -> None:
    """Per scene: PAD's Recognizer vs the tutorial pipeline run template by template."""
    from perception.recognition import Recognizer
    from perception.reproduce import TABLE1, _templates

    templates = _templates()
    rec = Recognizer(templates, seed=0)
    specs = [s for s in TABLE1.trials(False, 1) if s.condition == "plain" and s.index % 100 < 3 * trials]
    stats = {"pad": [0, 0.0], "tutorial": [0, 0.0]}
    tt = Turntable()
    cat = load_catalogue()
    for spec in specs:
        rng = np.random.default_rng(spec.seed)
        target = cat.get(spec.obj)
        yaw = float(rng.uniform(0, 360))
        off = rng.uniform(-0.03, 0.03, size=2)
        pose = np.eye(4)
        c, s = math.cos(math.radians(yaw)), math.sin(math.radians(yaw))
        pose[:2, :2] = [[c, -s], [s, c]]
        pose[:2, 3] = off
        angle = float(rng.uniform(0, 2 * math.pi))
        frame = tt.view([Body(object_mesh(target), pose @ resting_pose(target), spec.obj)], angle, seed=spec.seed)
        t0 = time.perf_counter()
        dets = rec.find(frame.cloud())
        stats["pad"][1] += time.perf_counter() - t0
        stats["pad"][0] += bool(dets) and dets[0].name == spec.obj
        view = object_views(tt, [frame], [angle])[0][:, :3]
        t0 = time.perf_counter()
        best = ("", -1.0)
        reg = o3d.pipelines.registration
        for name, views in templates.items():
            for tpl in views:
                voxel = choose_voxel(tpl[:, :3], view)
                t = tutorial(tpl[:, :3], view, voxel, 0)
                fit = reg.evaluate_registration(
                    o3d.geometry.PointCloud(o3d.utility.Vector3dVector(tpl[:, :3])),
                    o3d.geometry.PointCloud(o3d.utility.Vector3dVector(view)), voxel, t,
                ).fitness
                if fit > best[1]:
                    best = (name, fit)
        stats["tutorial"][1] += time.perf_counter() - t0
        stats["tutorial"][0] += best[0] == spec.obj
    n = len(specs)
    print("\n| recognition | scenes | correct | mean time per scene (s) |")
    print("|---|---|---|---|")
    for name, (ok, tsum) in stats.items():
        print(f"| {name} | {n} | {ok}/{n} | {tsum / max(1, n):.2f} |")


if __name__ == "__main__":
    main()
