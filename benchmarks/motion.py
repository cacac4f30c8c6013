"""Action recognition on real recordings: PAD's HMM classifier vs 1-NN DTW, in one process.

Every set `<name>/<name>_{TRAIN,TEST}.ts` under the motion folder (default: the
reference data's, `$PAD_REFERENCE/motion`) is read with PAD's `.ts` reader and classified by

- `HMMClassifier(seed=0)`: the auto mode (settings chosen by CV on the TRAIN split only);
- `HMMClassifier.paper(seed=0)`: the paper's configuration (10 states, 8 symbols, ergodic);
- 1-NN DTW from dtaidistance (C implementation), full window and a Sakoe-Chiba band of 10 %
  of the longer series (dtaidistance's `window` counts the diagonal: radius r is window r+1).

It prints accuracy, fit / predict wall time and CPU time (this process and the pool's
workers) per set and method, the auto mode's chosen
settings and CV accuracy, and whether auto >= the better DTW window. `--out DIR` also
writes results.json, results.md and results.png.
Usage: .venv/bin/python benchmarks/motion.py [--data DIR] [--sets A,B] [--workers N] [--out DIR]
"""

from __future__ import annotations

import argparse
import io
import json
import os
import resource
import sys
import time
from pathlib import Path
from typing import Any

# Run as a script, this file's folder comes first on sys.path and a sibling (perception.py)
# would shadow the package of that name: put the repository root there instead.
sys.path[:1] = [str(Path(__file__).resolve().parents[1])]

import numpy as np  # noqa: E402

from learning.actions.data import LabelledSequences, read_ts_file  # noqa: E402
from learning.actions.hmm import HMMClassifier  # noqa: E402

BAND = 0.10


def default_data() -> Path | None:
    ref = os.environ.get("PAD_REFERENCE")
    return Path(ref) / "motion" if ref else None


def dtw_1nn(train: LabelledSequences, test: LabelledSequences, band: float | None) -> list[str]:
    """1-NN under DTW (squared-Euclidean local cost, dtaidistance); band: radius as a share of length."""
    from dtaidistance import dtw, dtw_ndim

    uni = train.sequences[0].shape[1] == 1
    tr = [np.ascontiguousarray(s[:, 0] if uni else s, dtype=np.double) for s in train.sequences]
    pred = []
    for q in test.sequences:
        qa = np.ascontiguousarray(q[:, 0] if uni else q, dtype=np.double)
        best, label = np.inf, train.labels[0]
        for s, y in zip(tr, train.labels, strict=True):
            kw = {} if band is None else {"window": int(round(band * max(len(qa), len(s)))) + 1}
            d = dtw.distance_fast(qa, s, **kw) if uni else dtw_ndim.distance_fast(qa, s, **kw)
            if d < best:
                best, label = d, y
        pred.append(label)
    return pred


def _cpu() -> float:
    """CPU seconds of this process and its finished children (the pool's workers)."""
    own, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _accuracy(pred: list[str], truth: tuple[str, ...]) -> float:
    return float(np.mean([p == t for p, t in zip(pred, truth, strict=True)]))


def run_set(name: str, folder: Path, workers: int | None) -> dict[str, Any]:
    train = read_ts_file(folder / f"{name}_TRAIN.ts")
    test = read_ts_file(folder / f"{name}_TEST.ts")
    rows: list[dict[str, Any]] = []
    chosen: dict[str, Any] = {}
    for method, make in (("HMM auto", lambda: HMMClassifier(seed=0, workers=workers)),
                         ("HMM paper", lambda: HMMClassifier.paper(seed=0))):
        clf = make()
        c0, t0 = _cpu(), time.perf_counter()
        clf.fit(list(train.sequences), list(train.labels))
        t1 = time.perf_counter()
        pred = clf.predict(list(test.sequences))
        t2 = time.perf_counter()
        rows.append({"method": method, "accuracy": _accuracy(pred, test.labels), "fit_s": t1 - t0,
                     "predict_s": t2 - t1, "cpu_s": _cpu() - c0})
        if clf.selection is not None:
            chosen = {"config": {k: v for k, v in clf.config().items() if k not in ("seed", "n_restarts", "n_iter")},
                      "cv_accuracy": clf.selection.cv_accuracy, "n_folds": clf.selection.n_folds,
                      "tried": len(clf.selection.trials), "selection_s": clf.selection.seconds,
                      "members": 1 + len(clf.ensemble), "members_cv": clf.selection.members_cv}
        print(f"  {name:<24} {method:<12} {rows[-1]['accuracy']:.4f}  fit {t1 - t0:7.1f} s  predict {t2 - t1:6.1f} s"
              f"  cpu {rows[-1]['cpu_s']:7.1f} s", flush=True)
    for method, band in (("1-NN DTW full", None), ("1-NN DTW 10%", BAND)):
        t0 = time.perf_counter()
        pred = dtw_1nn(train, test, band)
        rows.append({"method": method, "accuracy": _accuracy(pred, test.labels), "fit_s": 0.0,
                     "predict_s": time.perf_counter() - t0})
        print(f"  {name:<24} {method:<12} {rows[-1]['accuracy']:.4f}  predict {rows[-1]['predict_s']:6.1f} s", flush=True)
    return {"set": name, "n_train": len(train.sequences), "n_test": len(test.sequences),
            "channels": len(train.channels), "lengths": [min(len(s) for s in train.sequences),
                                                         max(len(s) for s in train.sequences)],
            "rows": rows, "auto": chosen}


def markdown(results: list[dict[str, Any]], load: tuple[float, float]) -> str:
    lines = ["| set | HMM auto | HMM paper | 1-NN DTW full | 1-NN DTW 10 % | auto >= DTW | auto fit+predict wall s "
             "| auto CPU s |", "|---|---|---|---|---|---|---|---|"]
    for r in results:
        acc = {row["method"]: row for row in r["rows"]}
        auto = acc["HMM auto"]
        best_dtw = max(acc["1-NN DTW full"]["accuracy"], acc["1-NN DTW 10%"]["accuracy"])
        lines.append(f"| {r['set']} | {auto['accuracy']:.4f} | {acc['HMM paper']['accuracy']:.4f} | "
                     f"{acc['1-NN DTW full']['accuracy']:.4f} | {acc['1-NN DTW 10%']['accuracy']:.4f} | "
                     f"{'yes' if auto['accuracy'] >= best_dtw else 'NO'} | {auto['fit_s'] + auto['predict_s']:.1f} | "
                     f"{auto['cpu_s']:.1f} |")
    lines += ["", "| set | auto: best settings | CV accuracy (folds) | settings tried | members averaged (their CV) |",
              "|---|---|---|---|---|"]
    for r in results:
        a = r["auto"]
        if a:
            c = a["config"]
            em = f"discrete {c['n_symbols']}" if c["emission"] == "discrete" else f"gaussian {c['covariance']}"
            top = f"left-right x {c['paths']} paths" if c["topology"] == "left-right" and c["paths"] > 1 else c["topology"]
            desc = (f"{top}, {c['n_states']} states, {em}, {c['features']}, {c['standardise']}, "
                    f"resample {c['resample'] or 'off'}")
            lines.append(f"| {r['set']} | {desc} | {a['cv_accuracy']:.4f} ({a['n_folds']}) | {a['tried']} | "
                         f"{a['members']} ({a['members_cv']:.4f}) |")
    lines += ["", f"Load average (1 min) at start / end: {load[0]:.1f} / {load[1]:.1f}."]
    return "\n".join(lines) + "\n"


def plot(results: list[dict[str, Any]], path: Path) -> None:
    from matplotlib.figure import Figure

    from domains.files import write_atomic

    methods = [row["method"] for row in results[0]["rows"]]
    fig = Figure(figsize=(1.6 + 1.6 * len(results), 3.6))
    ax = fig.add_subplot(1, 1, 1)
    width = 0.8 / len(methods)
    for j, m in enumerate(methods):
        vals = [next(row["accuracy"] for row in r["rows"] if row["method"] == m) for r in results]
        ax.bar(np.arange(len(results)) + (j - (len(methods) - 1) / 2) * width, vals, width, label=m)
    ax.set_xticks(range(len(results)), [r["set"] for r in results], fontsize=8)
    ax.set_ylim(0, 1)
    ax.set_ylabel("test accuracy")
    ax.legend(fontsize=7, loc="lower right")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, bbox_inches="tight")
    write_atomic(path, buf.getvalue())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, default=None, help="folder of <name>/<name>_{TRAIN,TEST}.ts sets")
    ap.add_argument("--sets", default="", help="comma-separated set names (default: every set found)")
    ap.add_argument("--workers", type=int, default=None, help="processes for the auto mode (default: up to 2)")
    ap.add_argument("--out", type=Path, default=None, help="folder for results.json/.md/.png")
    args = ap.parse_args()
    data = args.data or default_data()
    if data is None or not data.is_dir():
        sys.exit(f"benchmarks/motion.py: error: {data}: no such folder (give --data or set PAD_REFERENCE)")
    names = [n for n in args.sets.split(",") if n] or sorted(
        p.name for p in data.iterdir() if (p / f"{p.name}_TRAIN.ts").is_file())
    load0 = os.getloadavg()[0]
    print(f"motion sets in {data}: {', '.join(names)}; load average {load0:.1f}", flush=True)
    results = [run_set(n, data / n, args.workers) for n in names]
    text = markdown(results, (load0, os.getloadavg()[0]))
    print()
    print(text, end="")
    if args.out is not None:
        from domains.files import write_atomic

        write_atomic(args.out / "results.json", json.dumps(results, indent=1) + "\n")
        write_atomic(args.out / "results.md", text)
        plot(results, args.out / "results.png")
        print(f"wrote {args.out / 'results.json'}, results.md and results.png")


if __name__ == "__main__":
    main()
