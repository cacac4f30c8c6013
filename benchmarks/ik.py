"""Pose-IK benchmark on Baxter: executor.ik's Pinocchio DLS vs plain mink, TRAC-IK's protocol.

Targets: site poses (MuJoCo forward kinematics) of uniformly random joint vectors within the
limits, per arm; every query is seeded from the joint mid-range, tolerance 1e-5 (m and rad),
time budget 5 ms. Anchor: TRAC-IK's published Baxter figures (Beeson & Ames 2015): TRAC-IK
99.62 % success, 0.43 ms mean; KDL 61.07 %, 2.21 ms.

    .venv/bin/python benchmarks/ik.py            # 10,000 poses per arm, mink on 2,000 of them
    .venv/bin/python benchmarks/ik.py --n 500    # quick run
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import robots  # noqa: E402
from executor import ik  # noqa: E402
from robots.baxter import mujoco_model  # noqa: E402

TRAC_IK = {"TRAC-IK (published)": (99.62, 0.43), "KDL (published)": (61.07, 2.21)}


def targets(arm: str, n: int, seed: int) -> np.ndarray:
    """(n, 4, 4) gripper-site poses of random joint vectors within the limits (MuJoCo FK)."""
    robot = robots.load("baxter")
    m = mujoco_model.model(scene=False)
    d = mujoco.MjData(m)
    joints = robot.arms[arm].joints
    ranges = np.array([m.jnt_range[m.joint(j).id] for j in joints])
    rng = np.random.default_rng(seed)
    out = np.empty((n, 4, 4))
    site = m.site(robot.arms[arm].site)
    for i, q in enumerate(rng.uniform(ranges[:, 0], ranges[:, 1], size=(n, len(joints)))):
        mujoco_model.set_joints(m, d, dict(zip(joints, q, strict=True)), ctrl=False)
        mujoco.mj_kinematics(m, d)
        out[i] = np.eye(4)
        out[i, :3, :3] = d.site_xmat[site.id].reshape(3, 3)
        out[i, :3, 3] = d.site_xpos[site.id]
    return out


def run(
    backend: str, arm: str, poses: np.ndarray, tol: float, budget: float, clock: str
) -> dict[str, float]:
    """Solve every pose from the mid-range seed; success rate (%) and per-query time statistics (ms)."""
    robot = robots.load("baxter")
    site = robot.arms[arm].site
    s = ik.solver(robot, site, backend)
    s.clock = time.process_time if clock == "cpu" else time.perf_counter
    seed = 0.5 * (s.lower + s.upper)
    wall = np.empty(len(poses))
    cpu = np.empty(len(poses))
    ok = np.zeros(len(poses), dtype=bool)
    try:
        for i, T in enumerate(poses):
            c0, t0 = time.process_time(), time.perf_counter()
            r = ik.solve(
                robot,
                site,
                T,
                q_seed=seed,
                tol_pos=tol,
                tol_rot=tol,
                timeout=budget,
                backend=backend,
            )
            wall[i], cpu[i] = time.perf_counter() - t0, time.process_time() - c0
            ok[i] = r.success
    finally:
        s.clock = time.perf_counter
    ms = (cpu if clock == "cpu" else wall) * 1e3
    return {
        "n": len(poses),
        "success_pct": 100.0 * ok.mean(),
        "mean_ms": float(ms.mean()),
        "median_ms": float(np.median(ms)),
        "p95_ms": float(np.percentile(ms, 95)),
        "wall_mean_ms": float(wall.mean() * 1e3),
        "cpu_mean_ms": float(cpu.mean() * 1e3),
        "times_ms": ms.tolist(),
        "solved": ok.tolist(),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=10_000, help="poses per arm")
    ap.add_argument("--mink-n", type=int, default=2_000, help="poses per arm for plain mink (slow)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tol", type=float, default=1e-5)
    ap.add_argument("--budget", type=float, default=0.005, help="time budget per query (s)")
    ap.add_argument(
        "--clock",
        choices=("wall", "cpu"),
        default="wall",
        help="clock of the budget and of the reported times: wall (the contract's) or process CPU "
        "time (what a loaded shared machine does not inflate)",
    )
    ap.add_argument("--json", type=Path, help="also write the results as JSON")
    ap.add_argument("--png", type=Path, help="also plot the solve-time distributions (PNG)")
    args = ap.parse_args(argv)

    load_start = os.getloadavg()
    rows = []
    for k, arm in enumerate(("left", "right")):
        poses = targets(arm, args.n, args.seed + k)
        for backend, n in (("pinocchio-dls", args.n), ("mink", min(args.mink_n, args.n))):
            ik.solver(robots.load("baxter"), f"{arm}_gripper", backend)  # build outside the timing
            res = run(backend, arm, poses[:n], args.tol, args.budget, args.clock)
            rows.append({"arm": arm, "backend": backend, **res})
    load_end = os.getloadavg()

    print(
        f"Baxter pose IK: tolerance {args.tol:g} m / rad, budget {args.budget * 1e3:g} ms "
        f"({args.clock} clock), seed = mid-range"
    )
    print(
        f"load average (1 min) at start {load_start[0]:.2f}, at end {load_end[0]:.2f}; cores {os.cpu_count()}"
    )
    print()
    print(f"times in ms of {args.clock} clock; wall and CPU means both shown")
    print()
    print(
        "| arm | solver | n | success % | mean ms | median ms | p95 ms | wall mean ms | CPU mean ms |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['arm']} | {r['backend']} | {r['n']} | {r['success_pct']:.2f} | {r['mean_ms']:.3f} | "
            f"{r['median_ms']:.3f} | {r['p95_ms']:.3f} | {r['wall_mean_ms']:.3f} | {r['cpu_mean_ms']:.3f} |"
        )
    for name, (succ, mean) in TRAC_IK.items():
        print(f"| both | {name} | 10000 | {succ:.2f} | {mean:.2f} | | | | |")
    print()
    for arm in ("left", "right"):
        ours = next(r for r in rows if r["arm"] == arm and r["backend"] == "pinocchio-dls")
        mink = next(r for r in rows if r["arm"] == arm and r["backend"] == "mink")
        print(
            f"{arm}: speed-up over plain mink (mean time) {mink['mean_ms'] / ours['mean_ms']:.1f}x"
        )
    if args.json:
        payload = {"rows": rows, "load_start": load_start, "load_end": load_end, "args": vars(args)}
        args.json.write_text(json.dumps(payload, indent=2, default=str))
    if args.png:
        plot(rows, args.png, args.clock, args.budget)
    return 0


def plot(rows: list[dict], path: Path, clock: str, budget: float) -> None:
    """Cumulative share of poses solved against time, per arm and solver, with the TRAC-IK anchor."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for r in rows:
        t = np.asarray(r["times_ms"])[np.asarray(r["solved"], dtype=bool)]
        t.sort()
        share = 100.0 * np.arange(1, t.size + 1) / r["n"]
        ax.step(
            t, share, where="post", label=f"{r['arm']} {r['backend']} ({r['success_pct']:.2f} %)"
        )
    ax.axvline(0.43, color="k", ls=":", label="TRAC-IK mean 0.43 ms (99.62 %)")
    ax.set_xscale("log")
    ax.set_xlim(0.02, budget * 1e3 * 1.2)
    ax.set_xlabel(f"solve time ({clock} clock, ms)")
    ax.set_ylabel("poses solved (%)")
    ax.set_title("Baxter pose IK, tolerance 1e-5, seed = mid-range")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
