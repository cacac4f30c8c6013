"""The `pad demo` report folder: `index.md`, `index.html` (self-contained, stdlib html) and PNG figures.

The page is built once as a list of blocks (heading, text, table, code, images) and rendered to
both markdown and HTML, so the two always say the same. It is rewritten after every stage: a
run that stops shows what was done and a "stopped at stage X: reason" section.
"""

from __future__ import annotations

import html
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from domains.files import write_atomic
from pad.truth import STATE_TARGET_DEG, STATE_TARGET_MM, executor_tolerances, overlapping_action

if TYPE_CHECKING:
    from pad.demo import Run


@dataclass(frozen=True)
class Block:
    """One piece of the page: kind 'h1' | 'h2' | 'p' | 'table' | 'code' | 'images'."""

    kind: str
    text: str = ""
    rows: tuple[tuple[str, ...], ...] = ()  # table: first row is the header; images: (path, caption)


def _fmt(v: Any) -> str:
    if v is None:
        return "N/A"
    if isinstance(v, float):
        return f"{v:.3g}" if abs(v) < 1e-2 and v != 0 else f"{v:.2f}"
    if isinstance(v, list | tuple):
        return "(" + ", ".join(_fmt(x) for x in v) + ")"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return str(v)


def _matches(step: dict[str, Any]) -> str:
    """'yes', or which of action/tool/part/reference differ and what the truth has."""
    if step.get("matches_truth") is None:
        return "N/A"
    if step["matches_truth"]:
        return "yes"
    diff = step.get("differs_from_truth") or {}
    return "**no**: " + ", ".join(f"{k} is {_fmt(v)}" for k, v in diff.items())


def _fmt3(v: Any) -> str:
    return "N/A" if v is None else f"{float(v):.3f}"


def _yes(b: Any) -> str:
    return "N/A" if b is None else ("yes" if b else "**no**")


# ----------------------------------------------------------------------------------- page


def blocks(run: Run) -> list[Block]:
    """The report's content, top to bottom, from whatever stages have run."""
    d = run.data
    out: list[Block] = [Block("h1", "PAD demo: learning the paper's assembly from a simulated demonstration")]
    cfg = run.config
    status = "complete" if run.stopped is None and _all_ran(run) else ("STOPPED" if run.stopped else "in progress")
    out.append(Block("p", f"Scenario `{cfg.scenario}` (paper Table 4), seed {cfg.seed}, "
                          f"{'quick (reduced) run' if cfg.quick else 'full run'}; status: **{status}**."))
    if run.stopped is not None:
        out.append(Block("h2", "Stopped"))
        out.append(Block("p", f"stopped at stage {run.stopped.name}: {run.stopped.error} "
                              f"(exit code {run.stopped.exit_code}). The sections below show what ran before."))
    out.append(Block("h2", "Stages"))
    rows: list[tuple[str, ...]] = [("stage", "status", "wall s", "CPU s", "result")]
    for r in run.records:
        result = r.summary or r.error
        if r.warnings:
            result += "; **warning**: " + "; ".join(r.warnings)
        rows.append((r.title, r.status, f"{r.seconds:.1f}", f"{r.cpu_seconds:.1f}", result))
    rows.append(("total", "", f"{sum(r.seconds for r in run.records):.1f}",
                 f"{sum(r.cpu_seconds for r in run.records):.1f}", ""))
    out.append(Block("table", rows=tuple(rows)))
    load = d.get("host", {})
    if load:
        out.append(Block("p", f"Host: {load.get('cpus')} CPUs, load average {_fmt(load.get('load_start'))} at the start "
                              f"and {_fmt(load.get('load_now'))} at the last stage (a CPU time below the wall time "
                              "means the machine was shared). Target for the full run: under 3 minutes on 2 cores."))

    if "demonstration" in d:
        dm = d["demonstration"]
        out.append(Block("h2", "1. The demonstration"))
        out.append(Block("p", f"Folder `{dm['folder']}` (the demonstration-folder format `pad learn` reads): "
                              "turntable views per object "
                              f"{', '.join(f'{k} {v}' for k, v in dm['views'].items())}; skeleton stream of "
                              f"{dm['skeleton_samples']} samples at {dm['rate_hz']} Hz; {dm['steps']} assembled-part "
                              f"models ({dm['state_views']} views each). `truth.json` is read only for the "
                              "ground-truth columns of this report."))
    if "recognition" in d:
        rc = d["recognition"]
        out.append(Block("h2", "2. Objects recognised on the turntable"))
        out.append(Block("p", f"Template recogniser (perception.recognition) with a library of all "
                              f"{len(rc['library'])} catalogue objects. Fit: the share of the template's points "
                              "the view explains, mean over the object's views (the overlays show one view's). "
                              "Decision share: the recognised object's share of the summed fits of every "
                              "candidate (1.000 when no other object matched any view); it is the confidence "
                              f"the skill scripts carry. Accuracy {rc['accuracy']:.2f}."))
        rows = [("shown (truth)", "kind", "recognised", "fit", "decision share", "views", "correct")]
        for r in rc["objects"]:
            rows.append((r["shown"], r["kind"], _fmt(r["recognised"]), _fmt3(r.get("fit")), f"{r['confidence']:.3f}",
                         str(r["views"]), _yes(r["correct"])))
        out.append(Block("table", rows=tuple(rows)))
        out.extend(_images(run, "recognition"))
    if "actions" in d:
        ac = d["actions"]
        out.append(Block("h2", "3. Actions spotted in the skeleton stream"))
        out.append(Block("p", f"{ac['evidence']}; sliding window of 15 samples, step 1."))
        truth = (run.objects.get("truth") or {}).get("segments", [])
        steps = (d.get("scripts") or {}).get("steps", [])
        rows = [("#", "samples", "time (s)", "spotted action", "posterior", "demonstrated", "re-decided by the part")]
        for i, s in enumerate(ac["segments"], 1):
            real = overlapping_action(s, truth) if truth else None
            shown = "N/A" if not truth else (real or "nothing") + ("" if real == s["action"] else " (**differs**)")
            again = steps[i - 1] if i <= len(steps) else None
            redecided = "N/A" if again is None else (
                f"{again['action']} ({_fmt3(again.get('confidence', {}).get('action'))})")
            rows.append((str(i), f"{s['start']}-{s['end']}", f"{s['t_start_s']:.1f}-{s['t_end_s']:.1f}",
                         str(s["action"]), f"{s['posterior']:.3f}", shown, redecided))
        out.append(Block("table", rows=tuple(rows)))
        if truth:
            out.append(Block("p", "Demonstrated (truth): " + ", ".join(
                f"{t['action']} ({t['t_start']:.1f}-{t['t_end']:.1f} s)" for t in truth) + "."))
        out.extend(_images(run, "actions"))
    if "scripts" in d:
        out.append(Block("h2", "4. Skill scripts (Eq. 24) next to the ground truth"))
        out.append(Block("p", "State S = pose of the part in the reference's frame (Eq. 16): translation in mm, "
                              "Euler angles (Eq. 15) in degrees; error modulo the part's symmetry. "
                              f"Target: within {STATE_TARGET_MM:g} mm and {STATE_TARGET_DEG:g} deg. A bare-hand "
                              "action (inserting, aligning: they move alike) is re-decided with the step's part; "
                              "'spotted' is the label and posterior motion gave, 'confidence' the ones the script "
                              "carries. File: `scripts.json`."))
        rows = [("step", "action", "spotted (posterior)", "tool", "part", "reference", "learned S (mm; deg)",
                 "truth S (mm; deg)", "error mm", "error deg", "within 3 mm / 3 deg", "matches the truth",
                 "confidence")]
        for s in d["scripts"]["steps"]:
            t = s.get("truth") or {}
            conf = ", ".join(f"{k} {_fmt(v)}" for k, v in s.get("confidence", {}).items())
            sp = s.get("spotted")
            spotted = "N/A" if not sp else f"{sp['action']} ({sp['posterior']:.2f})"
            rows.append((str(s["step"]), s["action"], spotted, _fmt(s["tool"]), s["part"], s["reference"],
                         f"{_fmt(s['translation_mm'])}; {_fmt(s['euler_deg'])}",
                         f"{_fmt(t.get('translation_mm'))}; {_fmt(t.get('euler_deg'))}" if t else "N/A",
                         _fmt(s.get("error_mm")), _fmt(s.get("error_deg")), _yes(s.get("within_3mm_3deg")),
                         _matches(s), conf))
        out.append(Block("table", rows=tuple(rows)))
        out.extend(_images(run, "scripts"))
    if "problem" in d:
        out.append(Block("h2", "5. PDDL 3.0 problem (Fig. 10)"))
        out.append(Block("p", f"`problem.pddl` for `{d['problem']['domain']}`:"))
        out.append(Block("code", d["problem"]["text"]))
    if "plan" in d:
        pl = d["plan"]
        out.append(Block("h2", "6. Plan"))
        out.append(Block("p", f"Planner {pl['planner']}: {pl['status']}, {pl['length']} steps, cost {_fmt(pl['cost'])}, "
                              f"{pl['time_s']:.2f} s (constraints: {pl.get('compilation', '')}). File: `plan.pddl`."))
        if pl["plan"]:
            out.append(Block("code", "\n".join(pl["plan"])))
    if "validation" in d:
        v = d["validation"]
        out.append(Block("h2", "7. Validation"))
        fail = v.get("failure")
        out.append(Block("p", f"valid: **{_fmt(bool(v['valid']))}**; metric {_fmt(v.get('metric'))}; violated "
                              f"preferences: {', '.join(v.get('violated') or []) or 'none'}"
                              + (f"; first failure at step {fail['step']}: {fail['reason']}" if fail else "") + "."))
    if "execution" in d:
        ex = d["execution"]
        out.append(Block("h2", "8. Execution on the simulated Baxter"))
        timing = (f"simulated {ex['sim_time_s']:.1f} s in {ex['wall_time_s']:.1f} s wall (real-time factor "
                  f"{ex['real_time_factor']:.2f})" if "sim_time_s" in ex else "nothing was simulated")
        tol = executor_tolerances(ex)
        out.append(Block("p", f"success: **{_fmt(bool(ex['success']))}**; {timing}. Errors are the simulator's true "
                              "final state against S'i. The robot repeats a step until its own observation (the AR "
                              f"markers) is within {tol['observed_mm']:g} mm / {tol['observed_deg']:g} deg of S'i; "
                              f"the step succeeds when the true state is within {tol['true_mm']:g} mm / "
                              f"{tol['true_deg']:g} deg. The target of an assembly state is {STATE_TARGET_MM:g} mm / "
                              f"{STATE_TARGET_DEG:g} deg (last column). File: `execution.json`."))
        rows = [("#", "plan step", "attempts", "reached postcondition", "error mm", "error deg", "cause", "sim s",
                 f"within {STATE_TARGET_MM:g} mm / {STATE_TARGET_DEG:g} deg")]
        for s in ex["steps"]:
            mm, deg = s.get("error_mm"), s.get("error_deg")
            within = None if mm is None or deg is None else bool(mm <= STATE_TARGET_MM and deg <= STATE_TARGET_DEG)
            rows.append((str(s["step"]), s["text"], str(s["attempts"]), _yes(s["success"]), _fmt(mm),
                         _fmt(deg), _fmt(s.get("cause")) + (f": {s['detail']}" if s.get("detail") else ""),
                         f"{s.get('sim_time_s', 0.0):.1f}", _yes(within)))
        out.append(Block("table", rows=tuple(rows)))
        if ex.get("failure"):
            f = ex["failure"]
            where = f"plan step {f.get('step')} ({f.get('action')})" if f.get("step") else str(f.get("when", "start"))
            out.append(Block("p", f"Failure at {where}: {f.get('cause')}: {f.get('detail')}; later steps did not run."))
        out.extend(_images(run, "execute"))
    if "figures" in run.figures or run.figures.get("gmr"):
        out.append(Block("h2", "9. Primitive actions (GMR, like Figs. 22-23)"))
        out.extend(_images(run, "gmr"))
    notes = run.data.get("notes") or []
    if notes:
        out.append(Block("h2", "Notes"))
        for n in notes:
            out.append(Block("p", n))
    return out


def _all_ran(run: Run) -> bool:
    from pad.demo import STAGES

    return len(run.records) >= len(STAGES)


def _images(run: Run, stage: str) -> list[Block]:
    paths = run.figures.get(stage, [])
    if not paths:
        return []
    return [Block("images", rows=tuple((p, Path(p).stem.replace("_", " ").replace("-", " ")) for p in paths))]


def to_markdown(page: list[Block]) -> str:
    """Render blocks as GitHub-flavoured markdown."""
    out: list[str] = []
    for b in page:
        if b.kind == "h1":
            out.append(f"# {b.text}\n")
        elif b.kind == "h2":
            out.append(f"## {b.text}\n")
        elif b.kind == "p":
            out.append(b.text + "\n")
        elif b.kind == "code":
            out.append("```\n" + b.text.rstrip("\n") + "\n```\n")
        elif b.kind == "table":
            head, *body = b.rows
            cell = [[c.replace("|", "\\|").replace("\n", " ") for c in r] for r in b.rows]
            out.append("| " + " | ".join(cell[0]) + " |")
            out.append("|" + "---|" * len(head))
            out.extend("| " + " | ".join(r) + " |" for r in cell[1:])
            out.append("")
        elif b.kind == "images":
            out.extend(f"![{cap}]({p})" for p, cap in b.rows)
            out.append("")
    return "\n".join(out).rstrip("\n") + "\n"


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;
color:#222;line-height:1.45}
h1{font-size:1.6em;border-bottom:2px solid #c33;padding-bottom:.3em}h2{margin-top:1.8em;font-size:1.25em}
table{border-collapse:collapse;margin:.8em 0;font-size:.9em}th,td{border:1px solid #ccc;padding:.3em .55em;
text-align:left;vertical-align:top}th{background:#f3f3f3}tr:nth-child(even) td{background:#fafafa}
pre{background:#f6f8fa;padding:.8em;overflow-x:auto;font-size:.85em;border:1px solid #e3e3e3}
code{background:#f6f8fa;padding:0 .2em}figure{display:inline-block;margin:.5em;vertical-align:top}
figure img{max-width:520px;border:1px solid #ddd}figcaption{font-size:.8em;color:#555;text-align:center}
.stopped{background:#fff3f3;border-left:4px solid #c33;padding:.5em 1em}
"""


def _inline(text: str) -> str:
    """Escape, then the two markdown marks the page uses: **bold** and `code`."""
    import re

    s = html.escape(text)
    s = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", s)
    return re.sub(r"`(.+?)`", r"<code>\1</code>", s)


def to_html(page: list[Block], title: str = "PAD demo report") -> str:
    """Render blocks as one self-contained static HTML page (inline CSS, relative image links)."""
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"]
    stopped_next = False
    for b in page:
        if b.kind == "h1":
            out.append(f"<h1>{_inline(b.text)}</h1>")
        elif b.kind == "h2":
            out.append(f"<h2>{_inline(b.text)}</h2>")
            stopped_next = b.text == "Stopped"
        elif b.kind == "p":
            cls = ' class="stopped"' if stopped_next else ""
            out.append(f"<p{cls}>{_inline(b.text)}</p>")
            stopped_next = False
        elif b.kind == "code":
            out.append(f"<pre>{html.escape(b.text)}</pre>")
        elif b.kind == "table":
            head, *body = b.rows
            out.append("<table><thead><tr>" + "".join(f"<th>{_inline(c)}</th>" for c in head) + "</tr></thead><tbody>")
            out.extend("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>" for r in body)
            out.append("</tbody></table>")
        elif b.kind == "images":
            out.extend(f'<figure><a href="{html.escape(p, quote=True)}"><img src="{html.escape(p, quote=True)}" '
                       f'alt="{html.escape(cap, quote=True)}"></a><figcaption>{html.escape(cap)}</figcaption></figure>'
                       for p, cap in b.rows)
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def write_report(run: Run) -> tuple[Path, Path]:
    """Write index.md, index.html and demo.json (stage timings, data) atomically; returns the two pages."""
    from pad.demo import summary_json

    page = blocks(run)
    md = write_atomic(run.out / "index.md", to_markdown(page))
    page_html = write_atomic(run.out / "index.html", to_html(page))
    doc = {**summary_json(run), "data": run.data, "figures": run.figures}
    write_atomic(run.out / "demo.json", json.dumps(doc, indent=1, default=_plain) + "\n")
    return md, page_html


def _plain(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


# ----------------------------------------------------------------------------------- figures


def _save(fig: Any, path: Path) -> Path:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    return write_atomic(path, buf.getvalue())


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def heatmap(path: Path, labels_true: list[str], labels_pred: list[str], counts: np.ndarray, title: str) -> Path:
    """A confusion matrix (rows truth, columns decision), row-normalised, counts annotated."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(1.2 + 0.55 * len(labels_pred), 1.0 + 0.45 * len(labels_true)))
    rows = counts.sum(axis=1, keepdims=True)
    share = np.divide(counts, rows, out=np.zeros_like(counts, dtype=float), where=rows > 0)
    ax.imshow(share, cmap="Blues", vmin=0, vmax=1)
    ax.set_xticks(range(len(labels_pred)), labels_pred, rotation=45, ha="right")
    ax.set_yticks(range(len(labels_true)), labels_true)
    for i in range(counts.shape[0]):
        for j in range(counts.shape[1]):
            if counts[i, j]:
                ax.text(j, i, f"{int(counts[i, j])}", ha="center", va="center",
                        color="white" if share[i, j] > 0.5 else "black", fontsize=8)
    ax.set_xlabel("recognised")
    ax.set_ylabel("shown / demonstrated")
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def overlay(path: Path, items: list[tuple[str, Any, Any, np.ndarray, str, float]]) -> Path:
    """Recognition overlays: each scene view (grey) with the matched template moved onto it (red)."""
    from perception.registration import points_colours

    plt = _pyplot()
    n = len(items)
    cols = min(4, n)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.2 * cols, 3.0 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (shown, scene, template, T, name, score) in zip(axes.ravel(), items, strict=False):
        s, _ = points_colours(scene)
        t, _ = points_colours(template)
        t = t @ np.asarray(T)[:3, :3].T + np.asarray(T)[:3, 3]
        ax.scatter(s[:, 0], -s[:, 1], s=1, c="0.6")
        ax.scatter(t[:, 0], -t[:, 1], s=1, c="tab:red", alpha=0.5)
        ax.set_aspect("equal")
        ax.set_title(f"{shown} -> {name} (fit {score:.2f})", fontsize=9)
    fig.suptitle("Recognition: scene view (grey), matched template (red), camera image plane")
    fig.tight_layout()
    return _save(fig, path)


def registration_overlay(path: Path, items: list[tuple[str, np.ndarray, np.ndarray]]) -> Path:
    """Like Fig. 19: each assembled-part model (grey) with the part model registered onto it (red); x-z view."""
    plt = _pyplot()
    n = len(items)
    cols = min(3, n)
    rows = (n + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.0 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    for ax, (label, assembled, part) in zip(axes.ravel(), items, strict=False):
        ax.scatter(assembled[:, 0], assembled[:, 2], s=1, c="0.6")
        ax.scatter(part[:, 0], part[:, 2], s=1, c="tab:red", alpha=0.6)
        ax.set_aspect("equal")
        ax.set_title(label, fontsize=9)
    fig.suptitle("Registration: assembled model (grey), part model at the estimated pose (red)")
    fig.tight_layout()
    return _save(fig, path)


def write_figures(run: Run) -> int:
    """Write every figure the run's data allows into `figures/`; returns how many were written."""
    folder = run.out / "figures"
    n = 0
    d = run.data
    overlays = run.objects.get("recognition_overlays") or []
    if overlays:
        run.figure("recognition", overlay(folder / "recognition-overlays.png", overlays))
        n += 1
    if "recognition" in d:
        rows = d["recognition"]["objects"]
        shown = [r["shown"] for r in rows]
        pred = sorted({*shown, *(str(r["recognised"]) for r in rows)})
        m = np.zeros((len(shown), len(pred)))
        for i, r in enumerate(rows):
            m[i, pred.index(str(r["recognised"]))] += 1
        run.figure("recognition", heatmap(folder / "confusion-objects.png", shown, pred, m, "Objects on the turntable"))
        n += 1
    truth = (run.objects.get("truth") or {}).get("segments", [])
    if "actions" in d and truth:
        labels_t = sorted({t["action"] for t in truth})
        segs = d["actions"]["segments"]
        pred = sorted({*labels_t, *(s["action"] for s in segs)}) + ["missed"]
        m = np.zeros((len(labels_t), len(pred)))
        for t in truth:  # each demonstrated action against the spotted segment overlapping it most
            best = overlapping_action(t, segs) or "missed"
            m[labels_t.index(t["action"]), pred.index(best)] += 1
        run.figure("actions", heatmap(folder / "confusion-actions.png", labels_t, pred, m, "Demonstrated actions"))
        n += 1
    regs = run.objects.get("registrations") or []
    if regs:
        run.figure("scripts", registration_overlay(folder / "registration-overlays.png", regs))
        n += 1
    prims = run.objects.get("primitives") or {}
    if prims:
        from learning.plots import plot_primitive

        drawn = run.objects.get("gmr_figures") or {}  # drawn beside the execution (pad.demo.stage_execute)
        for action, prim in sorted(prims.items()):
            paths = drawn[action] if action in drawn else plot_primitive(prim, folder, stem=f"gmr-{action}")
            for p in paths:
                run.figure("gmr", p)
                n += 1
        _pyplot().close("all")
    return n
